"""The design model: what a lab knows about its rig (datasheets, drawings, a scale), never the simulator's truth.

Every controller and identifier in this package is built from a `RigDatasheet` (or from one
updated by a stored identification, `with_identified_valve`). Nothing here imports
`rig_worker.plant`: a simulated rig's true parameters (its oil, its worn valve, its delay)
cannot reach a controller (tests/rig_worker/controllers/test_design_model.py enforces it). The
simulated loop derives the datasheet of a simulated rig with `rig_worker.sim.design.datasheet_for`,
which copies only what a lab would know (geometry, supply setting, masses) and takes the
catalogue values for the rest.

Defaults: the paper's rig (Table 2 [T2]) and the catalogue values of RIG-DEFAULTS.md [DS]/[LIT].
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class RigDatasheet:
    """The rig as designed, SI units. Both actuators share it (their bike shares differ)."""

    supply_pressure_pa: float = 210e5  # [T2] the pump's setting
    tank_pressure_pa: float = 0.0  # return line, gauge
    area_a_m2: float = 256.4e-5  # [T2] piston area side A (drawing)
    area_b_m2: float = 256.4e-5  # [T2] side B
    stroke_m: float = 0.125  # [T2]
    dead_volume_m3: float = 1.0e-4  # [EST] manifold + hose per side (drawing)
    bulk_modulus_pa: float = 1.4e9  # [T2] oil catalogue (pure oil)
    internal_leakage_m3_s_pa: float = 1.3324e-16  # [T2] C_tl
    valve_rated_flow_m3_s: float = 1.0e-3  # [DS] 60 l/min at 35 bar per land
    valve_rated_dp_pa: float = 35e5  # [DS]
    valve_null_leakage_m3_s: float = 5.0e-5  # [DS/EST] 3 l/min at 210 bar
    valve_freq_hz: float = 80.0  # [LIT] the catalogue's typical spool curve (2nd order)
    valve_zeta: float = 0.7  # [LIT]
    io_delay_ticks: int = 1  # the controller's configured I/O latency [loop ticks]
    pressure_tau_s: float = 0.7e-3  # [DS] transducer lag
    output_max_v: float = 10.0  # [DS] valve command range
    piston_mass_kg: float = 4.0  # [T2]
    platform_mass_kg: float = 10.0  # [EST] wheel pan + adapter (drawing)
    with_bike: bool = True
    unsprung_front_kg: float = 8.0  # [EST] the motorcycle's data
    unsprung_rear_kg: float = 12.0  # [EST]

    def __post_init__(self) -> None:
        for name in (
            "supply_pressure_pa",
            "area_a_m2",
            "area_b_m2",
            "stroke_m",
            "bulk_modulus_pa",
            "valve_rated_flow_m3_s",
            "valve_rated_dp_pa",
            "valve_freq_hz",
            "valve_zeta",
            "output_max_v",
            "piston_mass_kg",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"datasheet {name} must be a positive finite number, got {value!r}")
        if not 0 <= self.io_delay_ticks <= 8:
            raise ValueError(f"datasheet io_delay_ticks must be in 0..8, got {self.io_delay_ticks}")

    @property
    def moving_mass_kg(self) -> float:
        """Mass moving rigidly with each rod (piston + platform) [kg]."""
        return self.piston_mass_kg + self.platform_mass_kg

    @property
    def area_ratio(self) -> float:
        """A_A / A_B (1 for a double-rod cylinder, 1.96 for the paper's 80/56 differential one)."""
        return self.area_a_m2 / self.area_b_m2

    @property
    def valve_coefficient(self) -> float:
        """Orifice coefficient per land K_v [m^3/s/sqrt(Pa)]: Q = K_v x_v sqrt(dp), x_v in [-1, 1]."""
        return self.valve_rated_flow_m3_s / float(np.sqrt(self.valve_rated_dp_pa))

    @property
    def chamber_volumes_m3(self) -> tuple[float, float]:
        """(V_A0, V_B0): each chamber's volume at mid-stroke, dead volume included [m^3]."""
        half = self.stroke_m / 2.0
        return self.dead_volume_m3 + self.area_a_m2 * half, self.dead_volume_m3 + self.area_b_m2 * half

    def hydraulic_coefficients(self) -> tuple[float, float, float]:
        """f1 [Pa/m], f2 [1/s], f3 [Pa/(s V sqrt(Pa))] of the load-pressure equation at mid-stroke.

        x3 = p_A - alpha p_B (alpha = A_B / A_A), x3' = f1 v + f2 x3 + f3 s(u) u (backstepping.py):
        f1 = -beta (A_A / V_A0 + alpha A_B / V_B0), f2 = -beta (C_tl + c_null) (1 / V_A0 + alpha / V_B0),
        f3 = 4 beta K_v / (u_max sqrt(2) V_t), V_t = V_A0 + V_B0. For a double-rod cylinder these are
        the paper's Eq. 7: f1 = -4 beta A / V_t, f2 = -4 beta C / V_t.
        """
        beta = self.bulk_modulus_pa
        v_a, v_b = self.chamber_volumes_m3
        alpha = self.area_b_m2 / self.area_a_m2
        c_null = self.valve_null_leakage_m3_s / self.supply_pressure_pa
        f1 = -beta * (self.area_a_m2 / v_a + alpha * self.area_b_m2 / v_b)
        f2 = -beta * (self.internal_leakage_m3_s_pa + c_null) * (1.0 / v_a + alpha / v_b)
        f3 = 4.0 * beta * self.valve_coefficient / (self.output_max_v * np.sqrt(2.0) * (v_a + v_b))
        return float(f1), float(f2), float(f3)

    def valve_weights(self) -> tuple[float, float]:
        """(k_A, k_B) of the direction-dependent valve term s(u) = k_A sqrt(dp_A) + k_B sqrt(dp_B)."""
        v_a, v_b = self.chamber_volumes_m3
        alpha = self.area_b_m2 / self.area_a_m2
        c = (v_a + v_b) / (2.0 * np.sqrt(2.0))
        return float(c / v_a), float(alpha * c / v_b)

    def with_identified_valve(self, freq_hz: float, zeta: float, delay_ticks: int) -> RigDatasheet:
        """The datasheet updated with a stored identification of the valve (hydraulic_id)."""
        return replace(
            self, valve_freq_hz=float(freq_hz), valve_zeta=float(zeta), io_delay_ticks=int(delay_ticks)
        )


DATASHEET = RigDatasheet()  # the paper's rig as designed
