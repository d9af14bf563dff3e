"""Parameters of the simulated rig (two servo-hydraulic actuators, sensors, I/O, motorcycle).

Names, kinds, units, ranges, defaults and sources live in ONE table,
`roadlab_core.rig_description.PLANT_PARAMETERS` (the server validates sim rigs against it): every
field below takes its default from there and `__post_init__` refuses exactly what the table
refuses. `PlantParams.to_array()` packs the values into the float64 vector the compiled plant
reads, indexed by the `P_*` constants below. The `*_factor` fields turn the nominal rig into the
"true" one (e.g. warm aerated oil: bulk modulus x0.7; valve gain +20 %); `nominal()` returns the
same rig with both factors at 1.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np
from numpy.typing import NDArray

from roadlab_core.rig_description import MAX_DELAY_TICKS, PLANT_PARAMETERS, plant_problems

GRAVITY_M_S2 = 9.81
PUMP_BAND_PA = 5e5  # pressure-compensator band of the pump: full flow 5 bar below the setting [Pa] [EST]
SUPPLY_LINE_COMPLIANCE_M3_PA = 2e-3 / 1.4e9  # oil in the P line and manifolds, 2 l [m^3/Pa] [EST]
GAS_EXPONENT = 1.4  # accumulator nitrogen, adiabatic (cycles of a second or less) [1] [LIT]
_D = {name: p.default for name, p in PLANT_PARAMETERS.items()}


@dataclass(frozen=True)
class PlantParams:
    """The simulated rig, SI units; see `roadlab_core.rig_description` for each field. Both actuators share the hardware."""

    # --- supply and cylinder (single-rod differential by default, paper 2.4.1) ---
    supply_pressure_pa: float = float(_D["supply_pressure_pa"])
    tank_pressure_pa: float = float(_D["tank_pressure_pa"])
    area_a_m2: float = float(_D["area_a_m2"])
    area_b_m2: float = float(_D["area_b_m2"])
    double_rod: bool = bool(_D["double_rod"])
    stroke_m: float = float(_D["stroke_m"])
    dead_volume_m3: float = float(_D["dead_volume_m3"])
    hose_volume_m3: float = float(_D["hose_volume_m3"])
    hose_bulk_modulus_pa: float = float(_D["hose_bulk_modulus_pa"])
    bulk_modulus_pa: float = float(_D["bulk_modulus_pa"])
    bulk_modulus_factor: float = float(_D["bulk_modulus_factor"])
    internal_leakage_m3_s_pa: float = float(_D["internal_leakage_m3_s_pa"])
    # --- servo valve, MOOG D661 class ---
    valve_rated_flow_m3_s: float = float(_D["valve_rated_flow_m3_s"])
    valve_rated_dp_pa: float = float(_D["valve_rated_dp_pa"])
    valve_gain_factor: float = float(_D["valve_gain_factor"])
    valve_freq_hz: float = float(_D["valve_freq_hz"])
    valve_zeta: float = float(_D["valve_zeta"])
    valve_rate_limit_per_s: float = float(_D["valve_rate_limit_per_s"])
    valve_null_leakage_m3_s: float = float(_D["valve_null_leakage_m3_s"])
    valve_linear_dp_pa: float = float(_D["valve_linear_dp_pa"])
    valve_null_bias: float = float(_D["valve_null_bias"])
    valve_null_drift: float = float(_D["valve_null_drift"])
    valve_null_drift_period_s: float = float(_D["valve_null_drift_period_s"])
    valve_threshold: float = float(_D["valve_threshold"])
    valve_hysteresis: float = float(_D["valve_hysteresis"])
    # --- structure (wheel pan on the rod end) and the shared supply ---
    structural_mode_hz: float = float(_D["structural_mode_hz"])
    structural_zeta: float = float(_D["structural_zeta"])
    rod_end_backlash_m: float = float(_D["rod_end_backlash_m"])
    pump_flow_m3_s: float = float(_D["pump_flow_m3_s"])
    accumulator_volume_m3: float = float(_D["accumulator_volume_m3"])
    accumulator_precharge_pa: float = float(_D["accumulator_precharge_pa"])
    # --- seal friction (smooth Stribeck) and end stops ---
    coulomb_friction_n: float = float(_D["coulomb_friction_n"])
    breakaway_ratio: float = float(_D["breakaway_ratio"])
    stribeck_velocity_m_s: float = float(_D["stribeck_velocity_m_s"])
    friction_smoothing_m_s: float = float(_D["friction_smoothing_m_s"])
    viscous_friction_n_s_m: float = float(_D["viscous_friction_n_s_m"])
    end_stop_stiffness_n_m: float = float(_D["end_stop_stiffness_n_m"])
    end_stop_damping_n_s_m: float = float(_D["end_stop_damping_n_s_m"])
    # --- moving parts of each actuator ---
    piston_mass_kg: float = float(_D["piston_mass_kg"])
    platform_mass_kg: float = float(_D["platform_mass_kg"])
    # --- sensors and I/O (B&R X20 class, 1 kHz) ---
    position_noise_m: float = float(_D["position_noise_m"])
    position_lsb_m: float = float(_D["position_lsb_m"])
    pressure_noise_pa: float = float(_D["pressure_noise_pa"])
    pressure_lsb_pa: float = float(_D["pressure_lsb_pa"])
    pressure_tau_s: float = float(_D["pressure_tau_s"])
    output_lsb_v: float = float(_D["output_lsb_v"])
    output_max_v: float = float(_D["output_max_v"])
    io_delay_ticks: int = int(_D["io_delay_ticks"])
    io_delay_fraction: float = float(_D["io_delay_fraction"])
    position_latency_s: float = float(_D["position_latency_s"])
    imperfections: bool = bool(_D["imperfections"])  # False: ideal sensors and valve, no friction
    # --- motorcycle, Honda Monkey 125 class, no rider, pitch plane ---
    bike_mass_kg: float = float(_D["bike_mass_kg"])
    front_weight_share: float = float(_D["front_weight_share"])
    wheelbase_m: float = float(_D["wheelbase_m"])
    sprung_pitch_inertia_kg_m2: float = float(_D["sprung_pitch_inertia_kg_m2"])
    unsprung_front_kg: float = float(_D["unsprung_front_kg"])
    unsprung_rear_kg: float = float(_D["unsprung_rear_kg"])
    suspension_front_n_m: float = float(_D["suspension_front_n_m"])
    suspension_rear_n_m: float = float(_D["suspension_rear_n_m"])
    suspension_front_n_s_m: float = float(_D["suspension_front_n_s_m"])
    suspension_rear_n_s_m: float = float(_D["suspension_rear_n_s_m"])
    tyre_front_n_m: float = float(_D["tyre_front_n_m"])
    tyre_rear_n_m: float = float(_D["tyre_rear_n_m"])
    tyre_damping_n_s_m: float = float(_D["tyre_damping_n_s_m"])
    with_bike: bool = bool(_D["with_bike"])

    def __post_init__(self) -> None:
        values = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in asdict(self).items()}
        problems = plant_problems(values, where="plant parameter")
        if problems:
            raise ValueError("; ".join(problems))
        if (
            self.double_rod
        ):  # both chambers have the annulus: every reader of area_a_m2 sees the same cylinder
            object.__setattr__(self, "area_a_m2", self.area_b_m2)

    # ---- derived quantities --------------------------------------------------------------
    @property
    def chamber_area_a_m2(self) -> float:
        """Area of chamber A [m^2] (= area_a_m2, which a double-rod rig sets to area_b_m2)."""
        return self.area_a_m2

    @property
    def area_ratio(self) -> float:
        """A_A / A_B (1.96 for the paper's 80/56 mm cylinder, 1 double-rod)."""
        return self.chamber_area_a_m2 / self.area_b_m2

    @property
    def moving_mass_kg(self) -> float:
        """Mass rigidly moving with each rod (piston + platform) [kg]."""
        return self.piston_mass_kg + self.platform_mass_kg

    @property
    def pan_stiffness_n_m(self) -> float:
        """Stiffness of the rod-end connection carrying the wheel pan [N/m]; 0 when the pan is rigid."""
        return self.platform_mass_kg * (2.0 * np.pi * self.structural_mode_hz) ** 2

    def static_supply_pressure_pa(self) -> float:
        """Supply pressure at rest [Pa]: the pump's compensator balancing the valves' null leakage
        (both actuators, 2 c (p_s - p_t) each); the setting itself with an ideal supply."""
        ps = self.supply_pressure_pa
        if self.pump_flow_m3_s <= 0.0:
            return ps
        g = self.pump_flow_m3_s / PUMP_BAND_PA
        leak = 2.0 * self.null_leak_conductance  # both actuators: c (p_s - p_A) + c (p_s - p_B) each
        return (g * ps + leak * self.tank_pressure_pa) / (g + leak)

    @property
    def valve_coefficient(self) -> float:
        """Nominal orifice coefficient K_v per land [m^3/s/sqrt(Pa)]: Q = K_v x_v sqrt(dp), x_v in [-1, 1]."""
        return self.valve_rated_flow_m3_s / np.sqrt(self.valve_rated_dp_pa)

    @property
    def null_leak_conductance(self) -> float:
        """Laminar conductance of each valve land at null [m^3/s/Pa] (P->A->T and P->B->T paths)."""
        return self.valve_null_leakage_m3_s / self.supply_pressure_pa

    def static_tyre_loads_n(self) -> tuple[float, float]:
        """Static wheel loads front, rear [N] (0 without the bike)."""
        if not self.with_bike:
            return 0.0, 0.0
        w = self.bike_mass_kg * GRAVITY_M_S2
        return self.front_weight_share * w, (1.0 - self.front_weight_share) * w

    def nominal(self) -> PlantParams:
        """The same rig with the true-vs-nominal factors at 1 (what a controller is designed for)."""
        return replace(self, bulk_modulus_factor=1.0, valve_gain_factor=1.0)

    def with_factors(self, bulk_modulus_factor: float, valve_gain_factor: float) -> PlantParams:
        return replace(self, bulk_modulus_factor=bulk_modulus_factor, valve_gain_factor=valve_gain_factor)

    def hydraulic_coefficients(self) -> tuple[float, float, float]:
        """f1 [Pa/m], f2 [1/s], f3 [Pa/(s V sqrt(Pa))] of Eq. 6-7 for THIS rig at mid-stroke.

        With V_t = 2 (dead volume + hose volume x beta / beta_hose + A stroke / 2) (both chambers at
        mid-stroke, the hoses as the oil volume of the same compliance) and the valve
        written as Q_L = K_v / (10 sqrt 2) sqrt(P_s - sign(u) P_L) u, u in volts:
        f1 = -4 beta A / V_t, f2 = -4 beta (C_tl + c_null) / V_t, f3 = 4 beta K_v / (10 sqrt(2) V_t).
        These are Eq. 7 with C_d w k_i / sqrt(rho) = K_v / (10 sqrt 2); the null-leakage of the
        valve lands adds to the paper's C_tl.
        """
        beta = self.bulk_modulus_pa * self.bulk_modulus_factor
        area = self.chamber_area_a_m2
        # the hoses' compliance as the oil volume that would have it
        hose = self.hose_volume_m3 * beta / self.hose_bulk_modulus_pa
        v_t = 2.0 * (self.dead_volume_m3 + hose + area * self.stroke_m / 2.0)
        kv = self.valve_coefficient * self.valve_gain_factor
        f1 = -4.0 * beta * area / v_t
        f2 = -4.0 * beta * (self.internal_leakage_m3_s_pa + self.null_leak_conductance) / v_t
        f3 = 4.0 * beta * kv / (self.output_max_v * np.sqrt(2.0) * v_t)
        return f1, f2, f3

    def true_over_nominal(self) -> NDArray[np.float64]:
        """(3,) f1, f2, f3 of this rig divided by those of its nominal twin."""
        return np.asarray(self.hydraulic_coefficients()) / np.asarray(self.nominal().hydraulic_coefficients())

    def hydraulic_natural_frequency_hz(self, moving_mass_kg: float | None = None) -> float:
        """Oil-column natural frequency at mid-stroke for `moving_mass_kg` (default piston + platform).

        Chamber compliance (V_0 + A x) / beta + V_hose / beta_hose per side; stiffness A^2 / C summed."""
        m = self.moving_mass_kg if moving_mass_kg is None else moving_mass_kg
        beta = self.bulk_modulus_pa * self.bulk_modulus_factor
        aa = self.chamber_area_a_m2
        hose = self.hose_volume_m3 / self.hose_bulk_modulus_pa  # hose compliance per side [m^3/Pa]
        c_a = (self.dead_volume_m3 + aa * self.stroke_m / 2) / beta + hose
        c_b = (self.dead_volume_m3 + self.area_b_m2 * self.stroke_m / 2) / beta + hose
        return float(np.sqrt((aa**2 / c_a + self.area_b_m2**2 / c_b) / m) / (2 * np.pi))

    def to_array(self) -> NDArray[np.float64]:
        """Pack into the float64 vector read by the compiled plant (indices P_*)."""
        p = np.zeros(P_SIZE)
        imp = self.imperfections
        loads = self.static_tyre_loads_n()
        sprung = self.bike_mass_kg - self.unsprung_front_kg - self.unsprung_rear_kg
        p[P_PS] = self.supply_pressure_pa
        p[P_PT] = self.tank_pressure_pa
        p[P_AA] = self.chamber_area_a_m2
        p[P_AB] = self.area_b_m2
        p[P_STROKE] = self.stroke_m
        p[P_V0] = self.dead_volume_m3
        p[P_BETA] = self.bulk_modulus_pa * self.bulk_modulus_factor
        p[P_CIL] = self.internal_leakage_m3_s_pa
        p[P_KV] = self.valve_coefficient * self.valve_gain_factor
        p[P_WV] = 2.0 * np.pi * self.valve_freq_hz
        p[P_ZV] = self.valve_zeta
        p[P_RATE] = self.valve_rate_limit_per_s
        p[P_CNULL] = self.null_leak_conductance
        p[P_DPLIN] = self.valve_linear_dp_pa
        p[P_FC] = self.coulomb_friction_n if imp else 0.0
        p[P_FS] = self.coulomb_friction_n * self.breakaway_ratio if imp else 0.0
        p[P_VS] = self.stribeck_velocity_m_s
        p[P_VEPS] = self.friction_smoothing_m_s
        p[P_BV] = self.viscous_friction_n_s_m if imp else 0.0
        p[P_KSTOP] = self.end_stop_stiffness_n_m
        p[P_CSTOP] = self.end_stop_damping_n_s_m
        p[P_MP] = self.moving_mass_kg
        p[P_G] = GRAVITY_M_S2
        p[P_XN] = self.position_noise_m if imp else 0.0
        p[P_XQ] = self.position_lsb_m if imp else 0.0
        p[P_PN] = self.pressure_noise_pa if imp else 0.0
        p[P_PQ] = self.pressure_lsb_pa if imp else 0.0
        p[P_PTAU] = self.pressure_tau_s if imp else 0.0
        p[P_UQ] = self.output_lsb_v if imp else 0.0
        p[P_UMAX] = self.output_max_v
        p[P_DELAY] = float(self.io_delay_ticks)
        p[P_BIAS] = self.valve_null_bias if imp else 0.0
        p[P_DRIFT] = self.valve_null_drift if imp else 0.0
        p[P_DRIFT_W] = 2.0 * np.pi / self.valve_null_drift_period_s
        p[P_THRESH] = self.valve_threshold if imp else 0.0
        p[P_HYST] = self.valve_hysteresis if imp else 0.0
        p[P_DFRAC] = self.io_delay_fraction
        p[P_XLAT] = self.position_latency_s if imp else 0.0
        p[P_HOSE_C] = self.hose_volume_m3 / self.hose_bulk_modulus_pa
        p[P_BIKE] = 1.0 if self.with_bike else 0.0
        p[P_W0] = loads[0]
        p[P_W1] = loads[1]
        p[P_MS] = sprung
        p[P_IS] = self.sprung_pitch_inertia_kg_m2
        # CG of the sprung mass from its static moment balance (front wheel load minus unsprung)
        sprung_front = loads[0] / GRAVITY_M_S2 - self.unsprung_front_kg if self.with_bike else 0.5 * sprung
        p[P_LR] = sprung_front / sprung * self.wheelbase_m  # CG to rear axle
        p[P_LF] = self.wheelbase_m - p[P_LR]  # CG to front axle
        p[P_MU0] = self.unsprung_front_kg
        p[P_MU1] = self.unsprung_rear_kg
        p[P_KS0] = self.suspension_front_n_m
        p[P_KS1] = self.suspension_rear_n_m
        p[P_CS0] = self.suspension_front_n_s_m
        p[P_CS1] = self.suspension_rear_n_s_m
        p[P_KT0] = self.tyre_front_n_m
        p[P_KT1] = self.tyre_rear_n_m
        p[P_CT] = self.tyre_damping_n_s_m
        k_pan = self.pan_stiffness_n_m
        p[P_KPAN] = k_pan
        if k_pan > 0.0:  # the pan on its own spring: the piston moves alone in the cylinder
            p[P_MPIST] = self.piston_mass_kg
            p[P_MPAN] = self.platform_mass_kg
            p[P_CPAN] = 2.0 * self.structural_zeta * np.sqrt(k_pan * self.platform_mass_kg)
            p[P_GAP] = self.rod_end_backlash_m if imp else 0.0
            # static compression of the connection under the pan and its wheel's load
            p[P_ES0] = -(self.platform_mass_kg * GRAVITY_M_S2 + loads[0]) / k_pan
            p[P_ES1] = -(self.platform_mass_kg * GRAVITY_M_S2 + loads[1]) / k_pan
        else:
            p[P_MPIST] = self.moving_mass_kg
        p[P_QPUMP] = self.pump_flow_m3_s
        p[P_PBAND] = PUMP_BAND_PA
        p[P_ACCV] = self.accumulator_volume_m3
        p[P_ACCP0] = self.accumulator_precharge_pa
        p[P_CLINE] = SUPPLY_LINE_COMPLIANCE_M3_PA
        p[P_GASN] = GAS_EXPONENT
        return p


# ---- plant parameter vector indices ---------------------------------------------------------
(
    P_PS, P_PT, P_AA, P_AB, P_STROKE, P_V0, P_BETA, P_CIL, P_KV, P_WV, P_ZV, P_RATE, P_CNULL, P_DPLIN,
    P_FC, P_FS, P_VS, P_VEPS, P_BV, P_KSTOP, P_CSTOP, P_MP, P_G,
    P_XN, P_XQ, P_PN, P_PQ, P_PTAU, P_UQ, P_UMAX, P_DELAY,
    P_BIKE, P_W0, P_W1, P_MS, P_IS, P_LF, P_LR, P_MU0, P_MU1, P_KS0, P_KS1, P_CS0, P_CS1, P_KT0, P_KT1, P_CT,
    P_BIAS, P_DRIFT, P_DRIFT_W, P_THRESH, P_HYST, P_DFRAC, P_XLAT, P_HOSE_C,
    P_KPAN, P_CPAN, P_GAP, P_MPIST, P_MPAN, P_ES0, P_ES1,
    P_QPUMP, P_PBAND, P_ACCV, P_ACCP0, P_CLINE, P_GASN,
    P_SIZE,
) = range(69)  # fmt: skip

__all__ = ["GRAVITY_M_S2", "MAX_DELAY_TICKS", "PlantParams"]
