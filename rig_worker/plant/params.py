"""Parameters of the simulated rig (two servo-hydraulic actuators, sensors, I/O, motorcycle) with sourced defaults.

Every default cites its source: [T2] the paper's Table 2, [DS]/[LIT]/[EST] the tags of
`shared/paper/RIG-DEFAULTS.md`. `PlantParams.to_array()` packs the values into the float64
vector the compiled plant reads, indexed by the `P_*` constants below. The `*_factor`
fields turn the nominal rig into the "true" one (e.g. warm aerated oil: bulk modulus x0.7;
valve gain +20 %); `nominal()` returns the same rig with both factors at 1.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np
from numpy.typing import NDArray

GRAVITY_M_S2 = 9.81


@dataclass(frozen=True)
class PlantParams:
    """The simulated rig, SI units. Both actuators share the hydraulic hardware."""

    # --- supply and cylinder (double-rod: the paper's A is the 80/56 annulus on both sides) ---
    supply_pressure_pa: float = 210e5  # [T2] 210 bar
    tank_pressure_pa: float = 0.0  # gauge
    area_a_m2: float = 256.4e-5  # [T2] annulus of 80/56 mm
    area_b_m2: float = 256.4e-5  # [T2] same: the P_L model of Eq. 6 implies a symmetric cylinder
    stroke_m: float = 0.125  # [T2]/paper 2.4.1
    dead_volume_m3: float = 1.0e-4  # [EST] 0.1 l per side (hoses, manifold)
    bulk_modulus_pa: float = 1.4e9  # [T2] pure oil; RIG-DEFAULTS: effective 1.0 GPa (= x0.7)
    bulk_modulus_factor: float = 1.0  # true / nominal
    internal_leakage_m3_s_pa: float = 1.3324e-16  # [T2] C_tl, across the piston
    # --- servo valve, MOOG D661 class ---
    valve_rated_flow_m3_s: float = 1.0e-3  # [DS/EST] 60 l/min at full opening ...
    valve_rated_dp_pa: float = 35e5  # [DS] ... and 35 bar per land (70 bar across the valve)
    valve_gain_factor: float = 1.0  # true / nominal flow gain
    valve_freq_hz: float = 80.0  # [LIT/EST] spool 2nd order
    valve_zeta: float = 0.7  # [LIT/EST]
    valve_rate_limit_per_s: float = 1.0 / 6.5e-3  # [DS/EST] 0-100 % opening in 6.5 ms
    valve_null_leakage_m3_s: float = 5.0e-5  # [EST] 3 l/min P->T at 210 bar (laminar lands)
    valve_linear_dp_pa: float = 1.0e5  # orifice law regularised (linear) below this drop
    # --- seal friction (smooth Stribeck) and end stops ---
    coulomb_friction_n: float = 300.0  # [LIT/EST] PTFE servo seals
    breakaway_ratio: float = 1.3  # [EST]
    stribeck_velocity_m_s: float = 0.01  # [EST]
    friction_smoothing_m_s: float = 3e-3  # tanh width of the Coulomb term [EST, numerical]
    viscous_friction_n_s_m: float = 2000.0  # [EST]
    end_stop_stiffness_n_m: float = 1.0e7  # [EST] cushioned steel stop
    end_stop_damping_n_s_m: float = 2.0e4  # [EST]
    # --- moving parts of each actuator ---
    piston_mass_kg: float = 4.0  # [T2]
    platform_mass_kg: float = 10.0  # [EST] wheel pan + adapter on the rod
    # --- sensors and I/O (B&R X20 class, 1 kHz) ---
    position_noise_m: float = 0.5e-6  # [DS/EST] 0.5 LSB rms
    position_lsb_m: float = 1e-6  # [DS] 1 um SSI resolution
    pressure_noise_pa: float = 0.2e5  # [EST] rms, inside the +/-0.63 bar accuracy band
    pressure_lsb_pa: float = 250e5 / 32768  # [DS] 250 bar FS on a 16-bit input
    pressure_tau_s: float = 0.7e-3  # [DS/EST] transducer first-order lag
    output_lsb_v: float = 20.0 / 65536  # [DS] 16 bit over +/-10 V
    output_max_v: float = 10.0  # [DS]
    io_delay_ticks: int = 1  # [EST] one loop sample between reading and the valve seeing u
    imperfections: bool = True  # False: ideal sensors (no noise, no quantisation), no friction
    # --- motorcycle, Honda Monkey 125 class, no rider, pitch plane ---
    bike_mass_kg: float = 104.0  # [DS] curb
    front_weight_share: float = 0.47  # [EST]
    wheelbase_m: float = 1.145  # [DS]
    sprung_pitch_inertia_kg_m2: float = 8.0  # [EST]
    unsprung_front_kg: float = 8.0  # [EST]
    unsprung_rear_kg: float = 12.0  # [EST]
    suspension_front_n_m: float = 6.0e3  # [EST] wheel rate
    suspension_rear_n_m: float = 15.0e3  # [EST]
    suspension_front_n_s_m: float = 600.0  # [EST]
    suspension_rear_n_s_m: float = 1000.0  # [EST]
    tyre_front_n_m: float = 110e3  # [EST]
    tyre_rear_n_m: float = 130e3  # [EST]
    tyre_damping_n_s_m: float = 100.0  # [EST]
    with_bike: bool = True

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if isinstance(value, bool):
                continue
            if not np.isfinite(value):
                raise ValueError(f"plant parameter {name} must be finite")
        positive = [
            "supply_pressure_pa",
            "area_a_m2",
            "area_b_m2",
            "stroke_m",
            "dead_volume_m3",
            "bulk_modulus_pa",
            "bulk_modulus_factor",
            "valve_rated_flow_m3_s",
            "valve_rated_dp_pa",
            "valve_gain_factor",
            "valve_freq_hz",
            "valve_zeta",
            "valve_rate_limit_per_s",
            "valve_linear_dp_pa",
            "friction_smoothing_m_s",
            "piston_mass_kg",
            "output_max_v",
            "wheelbase_m",
        ]
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"plant parameter {name} must be positive, got {getattr(self, name)}")
        if self.io_delay_ticks < 0 or self.io_delay_ticks > MAX_DELAY_TICKS:
            raise ValueError(f"io_delay_ticks must be in 0..{MAX_DELAY_TICKS}")
        if not 0.0 < self.front_weight_share < 1.0:
            raise ValueError("front_weight_share must be in (0, 1)")

    # ---- derived quantities --------------------------------------------------------------
    @property
    def moving_mass_kg(self) -> float:
        """Mass rigidly moving with each rod (piston + platform) [kg]."""
        return self.piston_mass_kg + self.platform_mass_kg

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

        With V_t = 2 (dead volume + A stroke / 2) (both chambers at mid-stroke) and the valve
        written as Q_L = K_v / (10 sqrt 2) sqrt(P_s - sign(u) P_L) u, u in volts:
        f1 = -4 beta A / V_t, f2 = -4 beta (C_tl + c_null) / V_t, f3 = 4 beta K_v / (10 sqrt(2) V_t).
        These are Eq. 7 with C_d w k_i / sqrt(rho) = K_v / (10 sqrt 2); the null-leakage of the
        valve lands adds to the paper's C_tl.
        """
        beta = self.bulk_modulus_pa * self.bulk_modulus_factor
        v_t = 2.0 * (self.dead_volume_m3 + self.area_a_m2 * self.stroke_m / 2.0)
        kv = self.valve_coefficient * self.valve_gain_factor
        f1 = -4.0 * beta * self.area_a_m2 / v_t
        f2 = -4.0 * beta * (self.internal_leakage_m3_s_pa + self.null_leak_conductance) / v_t
        f3 = 4.0 * beta * kv / (self.output_max_v * np.sqrt(2.0) * v_t)
        return f1, f2, f3

    def true_over_nominal(self) -> NDArray[np.float64]:
        """(3,) f1, f2, f3 of this rig divided by those of its nominal twin."""
        return np.asarray(self.hydraulic_coefficients()) / np.asarray(self.nominal().hydraulic_coefficients())

    def hydraulic_natural_frequency_hz(self, moving_mass_kg: float | None = None) -> float:
        """Oil-column natural frequency at mid-stroke for `moving_mass_kg` (default piston + platform)."""
        m = self.moving_mass_kg if moving_mass_kg is None else moving_mass_kg
        beta = self.bulk_modulus_pa * self.bulk_modulus_factor
        v_a = self.dead_volume_m3 + self.area_a_m2 * self.stroke_m / 2
        v_b = self.dead_volume_m3 + self.area_b_m2 * self.stroke_m / 2
        return float(np.sqrt(beta / m * (self.area_a_m2**2 / v_a + self.area_b_m2**2 / v_b)) / (2 * np.pi))

    def max_velocity_m_s(self, load_pressure_fraction: float = 2.0 / 3.0) -> float:
        """Piston speed the fully open valve sustains at P_L = fraction x P_s [m/s] (nominal gain)."""
        dp_land = self.supply_pressure_pa * (1.0 - load_pressure_fraction) / 2.0
        return float(self.valve_coefficient * np.sqrt(dp_land) / self.area_a_m2)

    def to_array(self) -> NDArray[np.float64]:
        """Pack into the float64 vector read by the compiled plant (indices P_*)."""
        p = np.zeros(P_SIZE)
        imp = self.imperfections
        loads = self.static_tyre_loads_n()
        sprung = self.bike_mass_kg - self.unsprung_front_kg - self.unsprung_rear_kg
        p[P_PS] = self.supply_pressure_pa
        p[P_PT] = self.tank_pressure_pa
        p[P_AA] = self.area_a_m2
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
        return p


MAX_DELAY_TICKS = 8

# ---- plant parameter vector indices ---------------------------------------------------------
(
    P_PS, P_PT, P_AA, P_AB, P_STROKE, P_V0, P_BETA, P_CIL, P_KV, P_WV, P_ZV, P_RATE, P_CNULL, P_DPLIN,
    P_FC, P_FS, P_VS, P_VEPS, P_BV, P_KSTOP, P_CSTOP, P_MP, P_G,
    P_XN, P_XQ, P_PN, P_PQ, P_PTAU, P_UQ, P_UMAX, P_DELAY,
    P_BIKE, P_W0, P_W1, P_MS, P_IS, P_LF, P_LR, P_MU0, P_MU1, P_KS0, P_KS1, P_CS0, P_CS1, P_KT0, P_KT1, P_CT,
    P_SIZE,
) = range(48)  # fmt: skip
