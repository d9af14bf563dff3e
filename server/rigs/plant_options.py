"""What a simulated rig's `plant` may hold: the simulator's parameter names, their kinds and physical ranges.

The worker builds `rig_worker.plant.params.PlantParams(**plant)` from a sim rig's `plant` (and
from the plant parameters among its `imperfections`, see `rig_worker/backends/sim.py`), so a
key or value it would refuse is refused here already, at `POST/PATCH /api/rigs`, with 422
naming the key, instead of failing every run of the rig in pre-flight.

Why a table here and not an import of PlantParams: the worker depends on the server (it reads
`server.signal`), never the other way round; the server runs without the real-time stack, and
importing `rig_worker.plant` runs its numba cache bookkeeping. The names and kinds still have
one source, PlantParams: `tests/server/rigs/test_plant_options.py` holds this table against its
fields (same names and kinds, every default inside its range, both ends of every range
accepted by PlantParams' own checks), so a parameter added to the plant without a range here
fails the tests. The ranges themselves are new knowledge: what a servo-hydraulic road
simulator can physically be (generous: a lab may model an unusual rig, but not a negative mass).
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Literal

Kind = Literal["float", "int", "bool"]


@dataclass(frozen=True)
class PlantParameter:
    """One parameter: kind, unit and the closed range [low, high] a value must lie in.

    Quantities that must be positive get a small physical lower bound rather than "> 0": a
    supply pressure of 1e-300 Pa is positive, yet the simulator divides by it.
    """

    kind: Kind
    unit: str = ""
    low: float = 0.0
    high: float = math.inf

    def problem(self, value: object) -> str | None:
        """Why `value` is not acceptable, or None."""
        if self.kind == "bool":
            return None if isinstance(value, bool) else f"must be true or false, got {value!r}"
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"must be a number, got {value!r}"
        if self.kind == "int" and not isinstance(value, int):
            return f"must be an integer, got {value!r}"
        if not math.isfinite(value):
            return f"must be finite, got {value!r}"
        if not self.low <= value <= self.high:
            unit = f" {self.unit}" if self.unit else ""
            return f"must be in [{self.low:g}, {self.high:g}]{unit}, got {value!r}"
        return None


def _real(unit: str, low: float, high: float) -> PlantParameter:
    return PlantParameter("float", unit, low, high)


# PlantParams field -> range (rig_worker/plant/params.py explains each field and its default).
PLANT_PARAMETERS: dict[str, PlantParameter] = {
    # supply and cylinder
    "supply_pressure_pa": _real("Pa", 1e5, 70e6),  # 1 to 700 bar
    "tank_pressure_pa": _real("Pa", 0.0, 10e6),
    "area_a_m2": _real("m^2", 1e-6, 0.1),
    "area_b_m2": _real("m^2", 1e-6, 0.1),
    "stroke_m": _real("m", 1e-3, 2.0),  # RigGeometry.stroke_m: <= 2 m
    "dead_volume_m3": _real("m^3", 1e-7, 0.1),
    "bulk_modulus_pa": _real("Pa", 1e7, 1e10),  # foaming oil to steel-like
    "bulk_modulus_factor": _real("1", 0.01, 10.0),
    "internal_leakage_m3_s_pa": _real("m^3/(s Pa)", 0.0, 1e-9),
    # servo valve
    "valve_rated_flow_m3_s": _real("m^3/s", 1e-6, 0.1),
    "valve_rated_dp_pa": _real("Pa", 1e4, 70e6),
    "valve_gain_factor": _real("1", 0.01, 10.0),
    # the simulator resolves the spool with 4 RK4 sub-steps per 1 ms tick: above ~500 Hz (or a very
    # heavily damped spool) the integration itself goes unstable
    "valve_freq_hz": _real("Hz", 10.0, 500.0),
    "valve_zeta": _real("1", 0.05, 1.5),  # with 500 Hz: 2 zeta w h = 2.4 < 2.8, the RK4 limit
    "valve_rate_limit_per_s": _real("1/s", 1.0, 1e5),
    "valve_null_leakage_m3_s": _real("m^3/s", 0.0, 0.01),
    "valve_linear_dp_pa": _real("Pa", 1.0, 10e6),
    # seal friction and end stops
    "coulomb_friction_n": _real("N", 0.0, 1e5),
    "breakaway_ratio": _real("1", 1.0, 10.0),  # static friction >= Coulomb friction
    "stribeck_velocity_m_s": _real("m/s", 1e-5, 1.0),
    "friction_smoothing_m_s": _real("m/s", 1e-6, 1.0),
    "viscous_friction_n_s_m": _real("N s/m", 0.0, 1e7),
    "end_stop_stiffness_n_m": _real("N/m", 0.0, 1e10),
    "end_stop_damping_n_s_m": _real("N s/m", 0.0, 1e8),
    # moving parts
    "piston_mass_kg": _real("kg", 0.01, 1000.0),
    "platform_mass_kg": _real("kg", 0.0, 1000.0),
    # sensors and I/O
    "position_noise_m": _real("m", 0.0, 0.01),
    "position_lsb_m": _real("m", 0.0, 0.01),
    "pressure_noise_pa": _real("Pa", 0.0, 10e6),
    "pressure_lsb_pa": _real("Pa", 0.0, 10e6),
    "pressure_tau_s": _real("s", 0.0, 1.0),
    "output_lsb_v": _real("V", 0.0, 1.0),
    "output_max_v": _real("V", 0.1, 100.0),
    "io_delay_ticks": PlantParameter("int", "loop ticks", 0, 8),  # params.MAX_DELAY_TICKS
    "imperfections": PlantParameter("bool"),
    # motorcycle: the lightest bike outweighs the heaviest two unsprung masses, so the sprung mass
    # (bike minus unsprung) stays positive whichever of the three a rig sets
    "bike_mass_kg": _real("kg", 60.0, 1000.0),
    "front_weight_share": _real("1", 0.05, 0.95),
    "wheelbase_m": _real("m", 0.1, 5.0),  # RigGeometry.wheelbase_m: <= 5 m
    "sprung_pitch_inertia_kg_m2": _real("kg m^2", 0.01, 1000.0),
    "unsprung_front_kg": _real("kg", 0.5, 25.0),
    "unsprung_rear_kg": _real("kg", 0.5, 25.0),
    "suspension_front_n_m": _real("N/m", 1.0, 1e7),
    "suspension_rear_n_m": _real("N/m", 1.0, 1e7),
    "suspension_front_n_s_m": _real("N s/m", 0.0, 1e6),
    "suspension_rear_n_s_m": _real("N s/m", 0.0, 1e6),
    "tyre_front_n_m": _real("N/m", 1.0, 1e8),
    "tyre_rear_n_m": _real("N/m", 1.0, 1e8),
    "tyre_damping_n_s_m": _real("N s/m", 0.0, 1e6),
    "with_bike": PlantParameter("bool"),
}


def plant_problems(plant: dict[str, object], *, where: str = "plant", only_known: bool = False) -> list[str]:
    """Every problem of a `plant` dict, each naming its key; [] when the simulator accepts it.

    only_known: check the plant parameters among other options (a rig's `imperfections` may
    set any of them) and leave the other keys alone.
    """
    problems = []
    for key, value in plant.items():
        spec = PLANT_PARAMETERS.get(key)
        if spec is None:
            if not only_known:
                close = difflib.get_close_matches(key, PLANT_PARAMETERS, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                problems.append(f"{where}.{key[:100]}: unknown plant parameter{hint}")
            continue
        problem = spec.problem(value)
        if problem:
            problems.append(f"{where}.{key}: {problem}")
    return problems
