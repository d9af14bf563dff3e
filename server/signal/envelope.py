"""The rig's motion envelope (stroke, margin, velocity and acceleration limits) and how it is derived.

All values SI. Actuator coordinate: 0 m = fully retracted, `stroke_m` = fully extended.

Defaults (the paper's rig, RIG-DEFAULTS.md where the paper is silent):

- stroke 125 mm (paper, section 4), cylinder bore 80 mm / rod 56 mm: piston area
  A_p = pi/4 * 0.080^2 = 5.027e-3 m^2, annulus A_r = A_p - pi/4 * 0.056^2 = 2.564e-3 m^2
  (the paper's A).
- margin 5 mm at each end: the reference keeps this far from the end stops, so the runtime
  position trip (at the same margin) only fires on a tracking failure, not on the reference.
- mid-stroke = stroke / 2: the reference's mean sits there.
- velocity limit = valve flow / piston area. A MOOG D661 class valve rated Q_N = 60 l/min at
  dp_N = 70 bar across the valve (35 bar per land) follows Q = Q_N sqrt(dp / dp_N). With
  p_s = 210 bar and the customary design load p_L = 2/3 p_s = 140 bar, the valve drop is
  p_s - p_L = 70 bar, so Q = Q_N = 1.0e-3 m^3/s. Extending fills the cap side, the larger
  area, which is the binding direction: v_max = Q / A_p = 1.0e-3 / 5.027e-3 = 0.199 m/s
  (retracting would allow Q / A_r = 0.39 m/s; unloaded extension 0.345 m/s). References
  faster than this saturate the valve.
- acceleration limit = half the actuator force at p_L = 2/3 p_s on the weaker (annulus)
  side, over the moving mass: F = A_r * 140 bar = 35.9 kN; half of it is reserved for the
  static weight and the tyre/suspension forces the motorcycle returns; the moving mass is
  the piston (4 kg, paper) plus the heavier (rear, 53 %) share of a 104 kg motorcycle,
  59.1 kg. a_max = 0.5 * 35.9e3 / 59.1 = 304 m/s^2 (about 31 g).
- wheelbase 1.145 m (Honda Monkey 125): the rear wheel sees the road wheelbase / speed later
  (the paper's 100 ms is 1.145 m at 11.45 m/s, about 41 km/h).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from server.errors import BadInput

BAR_PA = 1.0e5  # Pa per bar
L_PER_MIN_M3_S = 1.0e-3 / 60.0  # m^3/s per l/min


@dataclass(frozen=True)
class Hydraulics:
    """What the velocity and acceleration limits are derived from (SI)."""

    bore_m: float = 0.080  # cylinder bore [m] (paper)
    rod_m: float = 0.056  # rod diameter [m] (paper)
    supply_pressure_pa: float = 210.0 * BAR_PA  # p_s [Pa] (paper)
    rated_flow_m3_s: float = 60.0 * L_PER_MIN_M3_S  # Q_N [m^3/s] at rated_drop_pa (D661 class, RIG-DEFAULTS)
    rated_drop_pa: float = 70.0 * BAR_PA  # dp_N across the valve, 35 bar per land [Pa]
    load_pressure_fraction: float = 2.0 / 3.0  # design load p_L / p_s [1]
    moving_mass_kg: float = 4.0 + 0.53 * 104.0  # piston (paper) + heavier wheel share of the bike [kg]
    force_reserve_fraction: float = 0.5  # share of the force kept for weight and tyre forces [1]

    @property
    def piston_area_m2(self) -> float:
        return math.pi / 4.0 * self.bore_m**2

    @property
    def annulus_area_m2(self) -> float:
        return math.pi / 4.0 * (self.bore_m**2 - self.rod_m**2)

    @property
    def design_flow_m3_s(self) -> float:
        """Valve flow at the design load: Q = Q_N sqrt((p_s - p_L) / dp_N) [m^3/s]."""
        drop = self.supply_pressure_pa * (1.0 - self.load_pressure_fraction)
        return self.rated_flow_m3_s * math.sqrt(drop / self.rated_drop_pa)

    @property
    def max_velocity_m_s(self) -> float:
        """Design flow over the larger (cap-side) area: the binding direction [m/s]."""
        return self.design_flow_m3_s / max(self.piston_area_m2, self.annulus_area_m2)

    @property
    def max_acceleration_m_s2(self) -> float:
        """Usable force on the weaker side at the design load over the moving mass [m/s^2]."""
        force = (
            min(self.piston_area_m2, self.annulus_area_m2)
            * self.supply_pressure_pa
            * self.load_pressure_fraction
        )
        return (1.0 - self.force_reserve_fraction) * force / self.moving_mass_kg


_DEFAULT_HYDRAULICS = Hydraulics()
DEFAULT_STROKE_M = 0.125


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
    wheelbase_m: float = 1.145

    def __post_init__(self) -> None:
        if math.isnan(self.mid_stroke_m):
            object.__setattr__(self, "mid_stroke_m", self.stroke_m / 2.0)
        values = asdict(self)
        bad = [k for k, v in values.items() if not (isinstance(v, int | float) and math.isfinite(v))]
        if bad:
            raise BadInput(f"rig envelope: {', '.join(bad)} must be finite numbers")
        for name in ("stroke_m", "max_velocity_m_s", "max_acceleration_m_s2", "wheelbase_m"):
            if values[name] <= 0:
                raise BadInput(f"rig envelope: {name} must be > 0, got {values[name]!r}")
        if self.margin_m < 0 or 2 * self.margin_m >= self.stroke_m:
            raise BadInput(
                f"rig envelope: margin_m {self.margin_m!r} must be >= 0 and leave room in the {self.stroke_m} m stroke"
            )
        if not (self.x_min_m < self.mid_stroke_m < self.x_max_m):
            raise BadInput(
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
            raise BadInput(
                f"speed_m_s must be a positive number to compute the rear delay, got {speed_m_s!r}"
            )
        return self.wheelbase_m / speed_m_s

    def with_overrides(self, **overrides: Any) -> RigEnvelope:
        """A copy with some fields replaced (None values are ignored); mid-stroke follows a new stroke."""
        given = {k: v for k, v in overrides.items() if v is not None}
        unknown = set(given) - set(asdict(self))
        if unknown:
            raise BadInput(f"rig envelope: unknown field(s) {', '.join(sorted(unknown))}")
        if "stroke_m" in given and "mid_stroke_m" not in given:
            given["mid_stroke_m"] = math.nan
        return replace(self, **given)

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RigEnvelope:
        return cls().with_overrides(**data)
