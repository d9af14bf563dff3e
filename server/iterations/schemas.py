"""Pydantic schemas of drive iterations: create (target, rig, controller, settings), read with steps and convergence, FRF."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from server.ids import BodyId, Text
from server.runs.schemas import ControllerSpec

IterationState = Literal["queued", "identifying", "iterating", "completed", "stopped", "failed", "aborted"]
ResponseChannel = Literal["axle_front_acc", "axle_rear_acc"]


class IterationSettingsIn(BaseModel):
    """How the drive is identified and corrected (roadlab_core.iteration.plan.IterationSettings)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    band_low_hz: float = Field(0.5, gt=0, le=100, description="corrected band, low edge [Hz]")
    band_high_hz: float = Field(30.0, gt=0, le=200, description="corrected band, high edge [Hz]")
    alpha: float = Field(0.8, gt=0, le=1, description="share of the correction applied per update [1]")
    first_level: float = Field(0.5, gt=0, le=1, description="first drive = this x Z r [1]")
    limit_share: float = Field(
        0.9,
        gt=0,
        le=1,
        description="share of the rig's stroke, velocity and acceleration a drive may use [1]",
    )
    identification_s: float = Field(60.0, ge=10, le=600, description="length of each identification run [s]")
    regularisation: float = Field(
        0.05, gt=0, le=1, description="Tikhonov lambda / largest singular value [1]"
    )
    min_coherence: float = Field(
        0.5, ge=0, lt=1, description="lines below this coherence are not corrected [1]"
    )
    rms_target: float = Field(
        0.05, gt=0, le=1, description="stop: relative RMS error per channel at most [1]"
    )
    damage_tolerance: float | None = Field(
        0.1,
        gt=0,
        le=1,
        description="stop: pseudo-damage ratio (k = 5) within 1 +/- this (null: no target) [1]",
    )
    peak_tolerance: float | None = Field(
        None, gt=0, le=1, description="stop: |peak error| at most (null: none) [1]"
    )
    psd_tolerance: float | None = Field(
        None, gt=0, le=1, description="stop: every band's PSD ratio within 1 +/- this (null: none) [1]"
    )
    max_iterations: int = Field(5, ge=0, le=20, description="drive updates after the first drive")
    seed: int = Field(1, ge=0, le=2**31 - 1, description="identification noise seed")

    @model_validator(mode="after")
    def _band(self) -> IterationSettingsIn:
        if not self.band_low_hz < self.band_high_hz:
            raise ValueError(
                f"band_low_hz ({self.band_low_hz}) must be below band_high_hz ({self.band_high_hz})"
            )
        return self


class IterationCreate(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: Text | None = Field(None, max_length=200)
    recording_id: BodyId = Field(description="the field recording holding the target")
    channels: dict[ResponseChannel, Text] = Field(
        min_length=1,
        max_length=2,
        description="rig response channel -> recording channel (m/s^2, or g converted at upload), "
        'e.g. {"axle_front_acc": "acc_front", "axle_rear_acc": "acc_rear"}',
    )
    start_s: float | None = Field(
        None, ge=-1e10, le=1e10, description="target window start in recording time [s]"
    )
    end_s: float | None = Field(
        None, ge=-1e10, le=1e10, description="target window end in recording time [s]"
    )
    rig_id: BodyId
    controller: ControllerSpec = Field(default_factory=ControllerSpec)
    settings: IterationSettingsIn = Field(default_factory=lambda: IterationSettingsIn.model_validate({}))


class StepRead(BaseModel):
    kind: Literal["probe", "identification", "drive"]
    index: int | None = Field(description="drives: 0 the first drive, k the k-th update")
    run_id: int | None
    run_state: str | None
    reference_id: int | None
    gain: float | None = Field(description="share of the update applied (the rest was cut by the limits)")
    limited_by: str | None
    noise_rms_m: list[float] | None = Field(description="identification noise rms per actuator [m]")
    worst_rms_error: float | None
    scores: list[dict[str, Any]] | None = Field(
        description="per channel: rms_error, rms_ratio, peak_error, trac, sprague_geers, psd_ratio, damage_ratio"
    )


class Convergence(BaseModel):
    index: list[int] = Field(description="drive index (0 = the first drive)")
    worst_rms_error: list[float]
    rms_error: dict[str, list[float]] = Field(description="per response channel [1]")


class IterationRead(BaseModel):
    id: int
    name: str
    state: IterationState
    message: str
    progress: float = Field(ge=0, le=1, description="runs finished / runs planned at most")
    rig_id: int
    recording_id: int
    channels: dict[str, str]
    start_s: float | None
    end_s: float | None
    controller: ControllerSpec
    settings: IterationSettingsIn
    stop_reason: str | None
    converged: bool
    unmet: list[str] | None
    best_index: int | None
    final_reference_id: int | None
    identification: dict[str, Any] | None
    job_id: int | None
    created_by: str | None
    created_at: datetime
    finished_at: datetime | None
    steps: list[StepRead] = Field(default_factory=list)
    convergence: Convergence | None = None


class IterationList(BaseModel):
    items: list[IterationRead]
    total: int
    offset: int
    limit: int


class FrfRead(BaseModel):
    frequency_hz: list[float]
    magnitude: list[list[list[float]]] = Field(description="[response][drive][line], (m/s^2)/m")
    phase_deg: list[list[list[float]]] = Field(description="[response][drive][line], deg")
    coherence: list[list[float]] = Field(description="[response][line], multiple coherence [1]")
    responses: list[str]
    drives: list[str]
    units: dict[str, str]
    band_hz: list[float]
    n_averages: int
