"""Pydantic schemas of references: create (from fits), upload options, read with the usage summary, list."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from roadlab_core.fatigue.editing import DEFAULT_FADE_S as EDIT_FADE_S
from roadlab_core.fatigue.editing import DEFAULT_WINDOW_S as EDIT_WINDOW_S
from roadlab_core.signal.reference import DEFAULT_FADE_S
from server.ids import BodyId, Text


class EnvelopeOverrides(BaseModel):
    """Replace parts of the rig envelope (defaults: the paper's rig, `roadlab_core.signal.envelope`)."""

    model_config = ConfigDict(extra="forbid")

    stroke_m: float | None = Field(None, gt=0, description="full stroke [m]")
    margin_m: float | None = Field(None, ge=0, description="kept free at each end [m]")
    mid_stroke_m: float | None = Field(None, gt=0, description="where the mean sits [m]; default stroke/2")
    max_velocity_m_s: float | None = Field(None, gt=0, description="|v| limit [m/s]")
    max_acceleration_m_s2: float | None = Field(None, gt=0, description="|a| limit [m/s^2]")
    wheelbase_m: float | None = Field(None, gt=0, description="front-to-rear distance for the delay [m]")


class ShapingFields(BaseModel):
    """How the reference is made safe (see `roadlab_core.signal.reference.ShapingOptions`)."""

    model_config = ConfigDict(extra="forbid")

    scale: float = Field(1.0, gt=0, description="amplitude factor before the limits [1]")
    target_peak_m: float | None = Field(
        None, gt=0, description="scale so the larger peak |x - mid| is this [m]"
    )
    scale_to_fit: bool = Field(False, description="scale down to fit the stroke instead of refusing")
    scale_to_velocity: bool = Field(False, description="scale down to the velocity limit instead of refusing")
    scale_to_acceleration: bool = Field(
        False, description="scale down to the acceleration limit instead of refusing"
    )
    fade_s: float = Field(DEFAULT_FADE_S, gt=0, description="fade-in and fade-out [s]")
    start_s: float | None = Field(None, description="window start in recording (source) time [s]")
    end_s: float | None = Field(None, description="window end in recording (source) time [s]")
    # damage options (roadlab_core/fatigue/damage_options.py, docs/fatigue.md)
    mode: Literal["scale", "keep_damage"] = Field(
        "scale",
        description="scale: scale the whole reference where allowed (keeps lambda^k of the damage); "
        "keep_damage: attenuate only what exceeds the rig's velocity/acceleration capacity",
    )
    min_damage_kept: float | None = Field(
        None, gt=0, le=1, description="refuse when an actuator keeps less of the road's damage at k = 5 [1]"
    )
    edit_keep: float | None = Field(
        None, ge=0.5, le=1, description="fatigue editing: drop low-damage windows keeping this fraction [1]"
    )
    edit_window_s: float = Field(EDIT_WINDOW_S, gt=0, le=60, description="fatigue editing window [s]")
    edit_fade_s: float = Field(EDIT_FADE_S, gt=0, le=30, description="cross-fade at each splice [s]")


class ReferenceCreate(ShapingFields):
    """A reference from fits: front and rear fits, or one fit with the rear delayed.

    The rear delay is `delay_s` if given, else wheelbase / `speed_m_s`, else wheelbase / the
    recording's speed. With `rear_fit_id` the two fits share the recording's time base and no
    delay is added unless `delay_s` is given.
    """

    name: Text | None = Field(None, max_length=200)
    front_fit_id: BodyId
    rear_fit_id: BodyId | None = None
    delay_s: float | None = Field(None, ge=0, le=10.0, description="rear delay [s] (paper: 0.1)")
    speed_m_s: float | None = Field(
        None, gt=0, description="vehicle speed for delay = wheelbase / speed [m/s]"
    )
    rig_id: BodyId | None = Field(None, description="take the envelope from this rig's geometry and limits")
    envelope: EnvelopeOverrides = Field(default_factory=lambda: EnvelopeOverrides.model_validate({}))


class ReferenceRead(BaseModel):
    id: int
    name: str
    kind: str  # "fits" | "upload"
    front_fit_id: int | None
    rear_fit_id: int | None
    recording_id: int | None
    rear_delay_s: float
    speed_m_s: float | None
    duration_s: float
    envelope: dict[str, float]
    options: dict[str, Any]
    parameters: dict[str, Any]
    usage: dict[str, Any] = Field(description="peaks vs limits on a dense grid (ReferenceUsage)")
    bandwidth_hz: float | None
    source_filename: str | None
    created_at: datetime


class ReferenceList(BaseModel):
    items: list[ReferenceRead]
    total: int
    offset: int
    limit: int


class ReferenceSamplesRead(BaseModel):
    """Samples at `rate_hz`; x/v/a/jerk are [front, rear] per sample (actuator coordinate, SI)."""

    reference_id: int
    rate_hz: float
    t_s: list[float]
    x_m: list[list[float]]
    v_m_s: list[list[float]]
    a_m_s2: list[list[float]]
    j_m_s3: list[list[float]]


class ReferencePreview(BaseModel):
    """A reference built but not stored (POST /api/references/preview): what creating it would store,
    and x/v/a [front, rear] per sample at `rate_hz` (at most about 2000 samples) for a plot."""

    name: str
    front_fit_id: int
    rear_fit_id: int | None
    rear_delay_s: float
    speed_m_s: float | None
    duration_s: float
    envelope: dict[str, float]
    options: dict[str, Any]
    usage: dict[str, Any] = Field(description="peaks vs limits on a dense grid (ReferenceUsage)")
    rate_hz: float
    t_s: list[float]
    x_m: list[list[float]]
    v_m_s: list[list[float]]
    a_m_s2: list[list[float]]
