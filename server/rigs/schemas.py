"""Pydantic schemas of rigs: geometry, safety limits (SI units in every name), create/update/read."""

from __future__ import annotations

import math
import re
from datetime import datetime
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, field_validator, model_validator

from roadlab_core.errors import InvalidInput
from roadlab_core.rig_description import DEFAULTS, plant_problems
from roadlab_core.signal.envelope import Hydraulics, plant_keys
from server.ids import Text, refuse_nul

_HYDRAULICS = Hydraulics()
RigKind = Literal["sim", "udp"]
# Plant and imperfection options are passed through to the simulator unchanged: scalars only.
PlantValue = float | int | bool | str

_HOST_PORT = re.compile(r"^(?P<host>[A-Za-z0-9.\-]+|\[[0-9A-Fa-f:]+\]):(?P<port>\d{1,5})$")


class RigGeometry(BaseModel):
    """Two-actuator motorcycle rig geometry. Defaults: the paper's rig (Ø80/56 mm, 125 mm stroke)
    under a Honda Monkey 125 (1.145 m wheelbase). Actuator coordinate 0 = fully retracted;
    a displacement reference x is commanded around `mid_stroke_m`."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    wheelbase_m: float = Field(default=1.145, gt=0, le=5.0, description="front-to-rear actuator distance [m]")
    stroke_m: float = Field(default=0.125, gt=0, le=2.0, description="cylinder stroke [m]")
    mid_stroke_m: float = Field(default=0.0625, ge=0, description="actuator position of reference zero [m]")
    piston_diameter_m: float = Field(default=0.080, gt=0, le=1.0, description="bore [m]")
    rod_diameter_m: float = Field(default=0.056, gt=0, le=1.0, description="rod diameter [m]")
    double_rod: bool = Field(
        default=bool(DEFAULTS["double_rod"]),
        description="cylinder type: false = single-rod differential (chamber A the full bore, B the annulus), "
        "true = double-rod (both chambers the annulus); a udp rig's controllers are derived from it "
        "(default: the simulated rig's default cylinder)",
    )

    @model_validator(mode="after")
    def _consistent(self) -> RigGeometry:
        if self.rod_diameter_m >= self.piston_diameter_m:
            raise ValueError("rod_diameter_m must be smaller than piston_diameter_m")
        if self.mid_stroke_m > self.stroke_m:
            raise ValueError("mid_stroke_m must lie within the stroke")
        return self

    @property
    def annulus_area_m2(self) -> float:
        return math.pi / 4.0 * (self.piston_diameter_m**2 - self.rod_diameter_m**2)

    def plant_keys(self) -> dict[str, PlantValue]:
        """The plant parameters this geometry states (the cylinder), for a udp rig's derived limits."""
        cap = math.pi / 4.0 * self.piston_diameter_m**2
        return {"double_rod": self.double_rod, "area_a_m2": cap, "area_b_m2": self.annulus_area_m2}


class RigLimits(BaseModel):
    """Software safety envelope of a rig (the worker's supervisor enforces it; it never replaces
    the rig's hardware interlocks). Velocity and acceleration defaults are the ones the
    references are shaped to (`roadlab_core.signal.envelope.Hydraulics`: the 60 l/min D661-class
    valve fully open on the default plant, the slower direction less a 25 % command reserve: 0.496
    m/s on today's default double-rod cylinder, 0.244 m/s on the paper's differential one; half the
    annulus force at 2/3 p_s over the moving mass, 260 m/s^2). A sim rig created with a `plant`
    gets both from its plant unless given (`sim_limits`). Pressure: 210 bar supply plus 10 % for
    inertial peaks."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    stroke_margin_m: float = Field(default=0.005, ge=0, description="keep-out at each stroke end [m]")
    max_velocity_m_s: float = Field(
        default=_HYDRAULICS.max_velocity_m_s, gt=0, description="largest reference velocity [m/s]"
    )
    max_acceleration_m_s2: float = Field(
        default=_HYDRAULICS.max_acceleration_m_s2, gt=0, description="largest reference acceleration [m/s^2]"
    )
    following_error_m: float = Field(default=0.03, gt=0, description="largest |x_ref - x| before a trip [m]")
    pressure_max_pa: float = Field(default=23.1e6, gt=0, description="largest chamber pressure [Pa]")
    # Optional supervisor tunables (rig_worker/safety/config.py); null = the supervisor's default.
    u_sat_v: float | None = Field(
        default=None, gt=0, description="command magnitude counted as saturated [V]"
    )
    saturation_max_s: float | None = Field(
        default=None, gt=0, description="longest continuous saturation [s]"
    )
    fade_s: float | None = Field(default=None, gt=0, description="fade-out duration after a trip [s]")
    stuck_s: float | None = Field(default=None, gt=0, description="unchanged feedback this long = stuck [s]")
    sensor_range_m: float | None = Field(
        default=None, gt=0, description="plausible reading beyond the stroke [m]"
    )
    pressure_sensor_max_pa: float | None = Field(
        default=None, gt=0, description="plausible pressure reading [Pa]"
    )
    stuck_velocity_m_s: float | None = Field(
        default=None, gt=0, description="reference speed above which stuck counts [m/s]"
    )
    link_timeout_s: float | None = Field(default=None, gt=0, description="rig-link watchdog [s]")


class RigLimitOverrides(BaseModel):
    """Per-run tightening of a rig's limits; every field optional. Loosening is refused."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    stroke_margin_m: float | None = Field(default=None, ge=0)
    max_velocity_m_s: float | None = Field(default=None, gt=0)
    max_acceleration_m_s2: float | None = Field(default=None, gt=0)
    following_error_m: float | None = Field(default=None, gt=0)
    pressure_max_pa: float | None = Field(default=None, gt=0)


def _check_address(value: str | None) -> str | None:
    if value is None:
        return None
    m = _HOST_PORT.match(value.strip())
    if not m or not 1 <= int(m.group("port")) <= 65535:
        raise ValueError("link_address must be host:port with a port in 1..65535")
    return value.strip()


def _check_scalars(value: dict[str, PlantValue] | None) -> dict[str, PlantValue] | None:
    if value is None:
        return None
    for key, v in value.items():
        if isinstance(v, float) and not math.isfinite(v):
            raise ValueError(f"{key} must be finite")
    return value


def _check_plant(value: dict[str, PlantValue] | None) -> dict[str, PlantValue] | None:
    problems = plant_problems(dict(value)) if value else []
    if problems:
        raise ValueError("; ".join(problems))
    return value


def _check_imperfections(value: dict[str, PlantValue] | None) -> dict[str, PlantValue] | None:
    """Imperfections may also set plant parameters (the simulator merges them): those get their ranges."""
    problems = plant_problems(dict(value), where="imperfections", only_known=True) if value else []
    if problems:
        raise ValueError("; ".join(problems))
    return value


LinkAddress = Annotated[Text | None, AfterValidator(_check_address)]
PlantOptions = Annotated[
    dict[str, PlantValue] | None, AfterValidator(_check_scalars), AfterValidator(refuse_nul)
]
PlantFields = Annotated[PlantOptions, AfterValidator(_check_plant)]
ImperfectionOptions = Annotated[PlantOptions, AfterValidator(_check_imperfections)]


class RigCreate(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: Text = Field(min_length=1, max_length=200)
    kind: RigKind = "sim"
    description: Text = Field(default="", max_length=2000)
    geometry: RigGeometry = Field(default_factory=lambda: RigGeometry())
    limits: RigLimits = Field(default_factory=lambda: RigLimits())
    plant: PlantFields = Field(
        default=None,
        description="sim only: true plant parameters for the simulator (SI): fields of "
        "rig_worker.plant.params.PlantParams, each within its physical range (roadlab_core/rig_description.py)",
    )
    imperfections: ImperfectionOptions = Field(
        default=None,
        description="sim only: e.g. bulk_modulus_factor, valve_gain_factor, seed, a sensor fault; "
        "plant parameters among them are range-checked like `plant`",
    )
    link_address: LinkAddress = Field(default=None, description="udp only: rig link address host:port")

    @field_validator("name")
    @classmethod
    def _strip_name(cls, v: str) -> str:
        if not v.strip():
            raise ValueError("name must not be blank")
        return v.strip()

    @model_validator(mode="after")
    def _kind_fields(self) -> RigCreate:
        if self.kind == "udp":
            if not self.link_address:
                raise ValueError("a udp rig needs link_address (host:port)")
            if self.plant or self.imperfections:
                raise ValueError("plant and imperfections apply to sim rigs only")
            # the velocity/acceleration defaults of the cylinder the geometry describes (its areas and type)
            self.limits = sim_limits(self.limits, self.geometry.plant_keys())
        else:
            if self.link_address:
                raise ValueError("link_address applies to udp rigs only")
            self.plant = dict(self.plant or {})
            self.imperfections = dict(self.imperfections or {})
            self.limits = sim_limits(self.limits, plant_keys(self.plant, self.imperfections))
        check_envelope(self.geometry, self.limits)
        return self


def sim_limits(limits: RigLimits, plant: dict[str, PlantValue]) -> RigLimits:
    """A sim rig's velocity and acceleration limits, where not given, derived from ITS plant
    (`Hydraulics.from_plant`: the valve, supply, areas and loads the simulator uses), so the
    references the server shapes for the rig are the ones `roadlab simulate --plant ...` shapes."""
    missing = {"max_velocity_m_s", "max_acceleration_m_s2"} - limits.model_fields_set
    if not missing or not plant:
        return limits
    try:
        hyd = Hydraulics.from_plant(plant)
        derived = {name: getattr(hyd, name) for name in missing}
    except InvalidInput as exc:
        raise ValueError(str(exc)) from None
    return limits.model_copy(update=derived)


def check_envelope(geometry: RigGeometry, limits: RigLimits) -> None:
    low, high = limits.stroke_margin_m, geometry.stroke_m - limits.stroke_margin_m
    if not low < geometry.mid_stroke_m < high:
        raise ValueError("mid_stroke_m must lie strictly inside the stroke minus its margins")


class RigUpdate(BaseModel):
    """PATCH body: only the given fields change; geometry and limits are replaced as a whole."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: Text | None = Field(default=None, min_length=1, max_length=200)
    description: Text | None = Field(default=None, max_length=2000)
    geometry: RigGeometry | None = None
    limits: RigLimits | None = None
    plant: PlantFields = None
    imperfections: ImperfectionOptions = None
    link_address: LinkAddress = None


class RigUtilisation(BaseModel):
    busy: bool
    current_run_id: int | None
    active_run_ids: list[int]
    queued_runs: int
    workers_seen_recently: int
    completed_runs: int
    run_hours: float = Field(description="sum of started-to-finished time of finished runs [h]")


class RigRead(BaseModel):
    id: int
    name: str
    kind: RigKind
    description: str
    geometry: RigGeometry
    limits: RigLimits
    plant: dict[str, PlantValue] | None
    imperfections: dict[str, PlantValue] | None
    link_address: str | None
    created_at: datetime
    updated_at: datetime
    utilisation: RigUtilisation | None = None
    limits_version: int = Field(default=1, description="version of `limits`; every change is a new one")
    limits_set_by: str | None = Field(default=None, description="who set this version of the limits")
    limits_set_at: datetime | None = None


class RigLimitVersionRead(BaseModel):
    version: int
    limits: RigLimits
    set_by: str
    set_at: datetime


class RigList(BaseModel):
    items: list[RigRead]
    total: int
    offset: int
    limit: int
