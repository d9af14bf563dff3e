"""The rig's motion envelope (stroke, margin, velocity and acceleration limits) and how it is derived.

All values SI. Actuator coordinate: 0 m = fully retracted, `stroke_m` = fully extended.

One source of truth for the rig's capacity: `Hydraulics.from_plant(plant)` reads the same
valve, supply, areas, masses and friction the simulator uses (`roadlab_core.rig_description`:
its defaults, a sim rig's `plant` overrides, with the DATASHEET values for what a lab cannot
know, e.g. the valve gain factor), so the server (a rig's default limits, the references it
shapes) and `roadlab simulate` (`envelope_for_plant`) derive the same envelope from the same
plant, and the simulated plant really reaches it (tests/roadlab_core/signal/test_envelope.py).

- velocity, per direction: the fully open valve's steady speed against the static load (piston,
  wheel pan and the wheel's share of the bike) and the seal friction, through the meter-in AND
  meter-out lands of a symmetric valve (Q = K_v sqrt(dp) per land, K_v from the rated flow at
  the rated drop per land):
      extending:  (A_A^3 + A_B^3) v^2 / K_v^2 + b v = A_A p_s - A_B p_t - W - F_c
      retracting: (A_A^3 + A_B^3) v^2 / K_v^2 + b v = A_B p_s - A_A p_t + W - F_c
  (the force balance A_A p_A - A_B p_B = W +/- friction with p_A, p_B given by the two lands).
  On the paper's 80/56 mm cylinder (A_A / A_B = 1.96) at 210 bar with a 60 l/min valve this is
  0.45 m/s extending and 0.32 m/s retracting: retracting is the slower direction, since the cap
  side's 1.96x larger outflow needs 3.8x the drop across its return land (the velocity ratio of
  a symmetric valve on a differential cylinder is about sqrt(A_A / A_B)). The reference's |v|
  limit is the slower direction times (1 - command_reserve_fraction): a reference at the limit
  leaves the controller a quarter of the valve's opening to correct errors.
- acceleration: half the force on the weaker (annulus) side at p_L = 2/3 p_s over the moving
  mass (piston + wheel pan + the heavier wheel share of the bike); the other half is kept for the
  static weight and the tyre/suspension forces the motorcycle returns.
- margin 5 mm at each end: the reference keeps this far from the end stops, so the runtime
  position trip (at the same margin) only fires on a tracking failure, not on the reference.
- mid-stroke = stroke / 2: the reference's mean sits there.
- wheelbase 1.145 m (Honda Monkey 125): the rear wheel sees the road wheelbase / speed later
  (the paper's 100 ms is 1.145 m at 11.45 m/s, about 41 km/h).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from roadlab_core.errors import InvalidInput
from roadlab_core.rig_description import DATASHEET_VALUES, DEFAULTS, PLANT_PARAMETERS, plant_problems

BAR_PA = 1.0e5  # Pa per bar
L_PER_MIN_M3_S = 1.0e-3 / 60.0  # m^3/s per l/min
GRAVITY_M_S2 = 9.81


def _d(name: str) -> float:
    return float(DEFAULTS[name])


def _default_loads() -> tuple[float, float]:
    moving = _d("piston_mass_kg") + _d("platform_mass_kg")
    bike = _d("bike_mass_kg") * GRAVITY_M_S2
    share = _d("front_weight_share")
    return (moving * GRAVITY_M_S2 + share * bike, moving * GRAVITY_M_S2 + (1.0 - share) * bike)


@dataclass(frozen=True)
class Hydraulics:
    """What the velocity and acceleration limits are derived from (SI; defaults: the default plant)."""

    supply_pressure_pa: float = _d("supply_pressure_pa")
    tank_pressure_pa: float = _d("tank_pressure_pa")
    area_a_m2: float = _d("area_b_m2") if DEFAULTS["double_rod"] else _d("area_a_m2")  # cap side
    area_b_m2: float = _d("area_b_m2")  # rod side
    rated_flow_m3_s: float = _d("valve_rated_flow_m3_s")  # per land at rated_drop_pa, full opening
    rated_drop_pa: float = _d("valve_rated_dp_pa")  # per land
    static_loads_n: tuple[float, float] = field(default_factory=_default_loads)  # front, rear [N] down
    coulomb_friction_n: float = _d("coulomb_friction_n")
    viscous_friction_n_s_m: float = _d("viscous_friction_n_s_m")
    moving_mass_kg: float = (
        _d("piston_mass_kg")
        + _d("platform_mass_kg")
        + max(_d("front_weight_share"), 1.0 - _d("front_weight_share")) * _d("bike_mass_kg")
    )  # piston + pan + the heavier wheel share of the bike [kg]
    command_reserve_fraction: float = 0.25  # share of the valve opening kept for the controller [1]
    load_pressure_fraction: float = 2.0 / 3.0  # design load p_L / p_s for the force [1]
    force_reserve_fraction: float = 0.5  # share of the force kept for weight and tyre forces [1]

    @classmethod
    def from_plant(cls, plant: Mapping[str, Any] | None = None) -> Hydraulics:
        """The hydraulics of a simulated rig's `plant` (keys of roadlab_core.rig_description; missing keys
        take their defaults, the keys a lab cannot know their DATASHEET_VALUES). InvalidInput names a bad key."""
        given = dict(plant or {})
        problems = plant_problems(given)
        if problems:
            raise InvalidInput("; ".join(problems))
        p: dict[str, Any] = {**DEFAULTS, **given, **DATASHEET_VALUES}
        area_b = float(p["area_b_m2"])
        area_a = area_b if p["double_rod"] else float(p["area_a_m2"])
        moving = float(p["piston_mass_kg"]) + float(p["platform_mass_kg"])
        bike = float(p["bike_mass_kg"]) if p["with_bike"] else 0.0
        share = float(p["front_weight_share"])
        loads = (
            (moving + share * bike) * GRAVITY_M_S2,
            (moving + (1.0 - share) * bike) * GRAVITY_M_S2,
        )
        friction = bool(p["imperfections"])
        return cls(
            supply_pressure_pa=float(p["supply_pressure_pa"]),
            tank_pressure_pa=float(p["tank_pressure_pa"]),
            area_a_m2=area_a,
            area_b_m2=area_b,
            rated_flow_m3_s=float(p["valve_rated_flow_m3_s"]) * float(p["valve_gain_factor"]),
            rated_drop_pa=float(p["valve_rated_dp_pa"]),
            static_loads_n=loads,
            coulomb_friction_n=float(p["coulomb_friction_n"]) if friction else 0.0,
            viscous_friction_n_s_m=float(p["viscous_friction_n_s_m"]) if friction else 0.0,
            moving_mass_kg=moving + max(share, 1.0 - share) * bike,
        )

    @property
    def piston_area_m2(self) -> float:
        """Cap-side area A_A [m^2]."""
        return self.area_a_m2

    @property
    def annulus_area_m2(self) -> float:
        """Rod-side area A_B [m^2]."""
        return self.area_b_m2

    @property
    def valve_coefficient(self) -> float:
        """K_v per land [m^3/s/sqrt(Pa)]: Q = K_v x_v sqrt(dp)."""
        return self.rated_flow_m3_s / math.sqrt(self.rated_drop_pa)

    def full_open_velocity_m_s(self, extending: bool, load_n: float) -> float:
        """Steady speed [m/s] (>= 0) of the fully open valve against the static load `load_n` (down)."""
        aa, ab, ps, pt = self.area_a_m2, self.area_b_m2, self.supply_pressure_pa, self.tank_pressure_pa
        drive = aa * ps - ab * pt - load_n if extending else ab * ps - aa * pt + load_n
        drive -= self.coulomb_friction_n
        if drive <= 0.0:
            return 0.0
        quad = (aa**3 + ab**3) / self.valve_coefficient**2  # [N s^2/m^2]
        b = self.viscous_friction_n_s_m
        return (-b + math.sqrt(b * b + 4.0 * quad * drive)) / (2.0 * quad)

    @property
    def extend_velocity_m_s(self) -> float:
        """Fully open, extending: the slower of the two actuators (the heavier load) [m/s]."""
        return min(self.full_open_velocity_m_s(True, w) for w in self.static_loads_n)

    @property
    def retract_velocity_m_s(self) -> float:
        """Fully open, retracting: the slower of the two actuators (the lighter load) [m/s]."""
        return min(self.full_open_velocity_m_s(False, w) for w in self.static_loads_n)

    @property
    def max_velocity_m_s(self) -> float:
        """The reference's |v| limit: the slower direction less the command reserve [m/s]."""
        v = (1.0 - self.command_reserve_fraction) * min(self.extend_velocity_m_s, self.retract_velocity_m_s)
        if not v > 0.0:
            raise InvalidInput(
                "rig envelope: the valve and supply cannot move this rig's load (no velocity capacity); "
                "check supply_pressure_pa, the areas and the masses"
            )
        return v

    @property
    def max_acceleration_m_s2(self) -> float:
        """Usable force on the weaker side at the design load over the moving mass [m/s^2]."""
        force = min(self.area_a_m2, self.area_b_m2) * self.supply_pressure_pa * self.load_pressure_fraction
        return (1.0 - self.force_reserve_fraction) * force / self.moving_mass_kg


_DEFAULT_HYDRAULICS = Hydraulics.from_plant({})
DEFAULT_STROKE_M = float(DEFAULTS["stroke_m"])


@dataclass(frozen=True)
class RigEnvelope:
    """Where and how fast an actuator may be commanded to move (SI; see the module docstring).

    stroke_m : full stroke [m]; 0 = fully retracted
    margin_m : kept free at each end [m]
    mid_stroke_m : where the reference's mean is placed [m]; default stroke / 2
    max_velocity_m_s : |v| limit [m/s]
    max_acceleration_m_s2 : |a| limit [m/s^2]
    wheelbase_m : front-to-rear wheel distance [m], for the rear delay wheelbase / speed
    """

    stroke_m: float = DEFAULT_STROKE_M
    margin_m: float = 0.005
    mid_stroke_m: float = field(default=math.nan)
    max_velocity_m_s: float = _DEFAULT_HYDRAULICS.max_velocity_m_s
    max_acceleration_m_s2: float = _DEFAULT_HYDRAULICS.max_acceleration_m_s2
    wheelbase_m: float = float(DEFAULTS["wheelbase_m"])

    def __post_init__(self) -> None:
        if math.isnan(self.mid_stroke_m):
            object.__setattr__(self, "mid_stroke_m", self.stroke_m / 2.0)
        values = asdict(self)
        bad = [k for k, v in values.items() if not (isinstance(v, int | float) and math.isfinite(v))]
        if bad:
            raise InvalidInput(f"rig envelope: {', '.join(bad)} must be finite numbers")
        for name in ("stroke_m", "max_velocity_m_s", "max_acceleration_m_s2", "wheelbase_m"):
            if values[name] <= 0:
                raise InvalidInput(f"rig envelope: {name} must be > 0, got {values[name]!r}")
        if self.margin_m < 0 or 2 * self.margin_m >= self.stroke_m:
            raise InvalidInput(
                f"rig envelope: margin_m {self.margin_m!r} must be >= 0 and leave room in the {self.stroke_m} m stroke"
            )
        if not (self.x_min_m < self.mid_stroke_m < self.x_max_m):
            raise InvalidInput(
                f"rig envelope: mid_stroke_m {self.mid_stroke_m!r} must lie inside "
                f"[{self.x_min_m:.4g}, {self.x_max_m:.4g}] m (stroke minus margins)"
            )

    @property
    def x_min_m(self) -> float:
        """Lowest position a reference may reach [m]."""
        return self.margin_m

    @property
    def x_max_m(self) -> float:
        """Highest position a reference may reach [m]."""
        return self.stroke_m - self.margin_m

    @property
    def excursion_available_m(self) -> float:
        """Largest symmetric |x - mid| that stays inside the margins [m]."""
        return min(self.mid_stroke_m - self.x_min_m, self.x_max_m - self.mid_stroke_m)

    def rear_delay_s(self, speed_m_s: float) -> float:
        """Time the rear wheel reaches what the front wheel saw: wheelbase / speed [s]."""
        if not (math.isfinite(speed_m_s) and speed_m_s > 0):
            raise InvalidInput(
                f"speed_m_s must be a positive number to compute the rear delay, got {speed_m_s!r}"
            )
        return self.wheelbase_m / speed_m_s

    def with_overrides(self, **overrides: Any) -> RigEnvelope:
        """A copy with some fields replaced (None values are ignored); mid-stroke follows a new stroke."""
        given = {k: v for k, v in overrides.items() if v is not None}
        unknown = set(given) - set(asdict(self))
        if unknown:
            raise InvalidInput(f"rig envelope: unknown field(s) {', '.join(sorted(unknown))}")
        if "stroke_m" in given and "mid_stroke_m" not in given:
            given["mid_stroke_m"] = math.nan
        return replace(self, **given)

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RigEnvelope:
        return cls().with_overrides(**data)


def plant_keys(
    plant: Mapping[str, Any] | None, imperfections: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """A sim rig's plant parameters: its `plant` and the plant keys among its `imperfections` (as the worker merges them)."""
    out = dict(plant or {})
    out.update({k: v for k, v in (imperfections or {}).items() if k in PLANT_PARAMETERS})
    return out


def envelope_for_plant(plant: Mapping[str, Any] | None = None, **overrides: Any) -> RigEnvelope:
    """The envelope of a simulated rig with this `plant` (stroke, wheelbase, velocity and acceleration
    limits from `Hydraulics.from_plant`); `overrides` (RigEnvelope fields, None ignored) on top.
    The server's sim-rig defaults and `roadlab simulate` both call this."""
    given = dict(plant or {})
    hyd = Hydraulics.from_plant(given)
    p = {**DEFAULTS, **given}
    base = RigEnvelope(
        stroke_m=float(p["stroke_m"]),
        max_velocity_m_s=hyd.max_velocity_m_s,
        max_acceleration_m_s2=hyd.max_acceleration_m_s2,
        wheelbase_m=float(p["wheelbase_m"]),
    )
    return base.with_overrides(**overrides)


__all__ = ["BAR_PA", "Hydraulics", "L_PER_MIN_M3_S", "RigEnvelope", "envelope_for_plant", "plant_keys"]
