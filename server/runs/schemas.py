"""Pydantic schemas of runs: creation, progress, traceability, list, and the worker-facing payloads."""

from __future__ import annotations

import math
from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from server.ids import BodyId
from server.rigs.schemas import RigLimitOverrides, RigLimits

ControllerKind = Literal["adaptive", "backstepping", "pid", "pid-dp"]
RunState = Literal["queued", "claimed", "running", "completed", "failed", "aborted", "interrupted"]


def _finite_gains(gains: dict[str, float]) -> dict[str, float]:
    for key, value in gains.items():
        if not math.isfinite(value):
            raise ValueError(f"gain {key} must be a finite number")
    return gains


class ControllerSpec(BaseModel):
    """Controller kind and its gains (names and units are the controller's; passed through)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    # = rig_worker presets.DEFAULT, by the rule: the best on the fresh held-out rigs among presets
    # with no limit cycle or trip there and the stability margin (docs/simulation.md, benchmarks/robustness.py)
    kind: ControllerKind = "backstepping"
    gains: dict[str, float] = Field(default_factory=dict)

    _gains = field_validator("gains")(_finite_gains)


class RunCreate(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    reference_id: BodyId
    rig_id: BodyId
    controller: ControllerSpec = Field(default_factory=ControllerSpec)
    limits: RigLimitOverrides = Field(
        default_factory=lambda: RigLimitOverrides(), description="tighten the rig's limits"
    )
    priority: int = Field(default=0, ge=-1000, le=1000, description="higher runs first")
    not_before: datetime | None = Field(default=None, description="not claimable before this UTC time")

    @field_validator("not_before")
    @classmethod
    def _aware(cls, v: datetime | None) -> datetime | None:
        if v is not None and v.tzinfo is None:
            raise ValueError("not_before must carry a timezone (UTC ISO 8601, e.g. 2026-01-01T00:00:00Z)")
        return v


class RunProgress(BaseModel):
    """What the worker last reported: fraction done [0..1], elapsed and remaining time [s]."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    fraction: float = Field(default=0.0, ge=0.0, le=1.0)
    elapsed_s: float = Field(default=0.0, ge=0.0)
    eta_s: float | None = Field(default=None, ge=0.0)
    metrics: dict[str, Any] = Field(default_factory=dict)


class RunTimestamps(BaseModel):
    created_at: datetime
    claimed_at: datetime | None
    started_at: datetime | None
    finished_at: datetime | None
    heartbeat_at: datetime | None
    abort_requested_at: datetime | None
    not_before: datetime | None


class RunTraceability(BaseModel):
    reference_id: int
    fit_id: int | None = Field(description="the front actuator's fit")
    rear_fit_id: int | None = Field(description="the rear actuator's fit, when not the front's delayed")
    recording_id: int | None
    controller_kind: ControllerKind
    gains: dict[str, float]
    limits: RigLimits
    server_version: str
    worker_software_version: str | None
    worker_id: int | None
    limits_version: int | None = Field(
        default=None, description="the rig's limits version `limits` came from"
    )
    limits_set_by: str | None = Field(default=None, description="who set that version of the rig's limits")
    created_by: str | None = Field(default=None, description="who queued the run (and its limit overrides)")


class RunRead(BaseModel):
    id: int
    state: RunState
    terminal_reason: str | None
    rig_id: int
    reference_id: int
    campaign_id: int | None
    block_id: int | None
    repetition: int | None
    controller: ControllerSpec
    limits: RigLimits
    limit_overrides: dict[str, float]
    priority: int
    attempt: int
    retry_of_id: int | None
    retried_by_id: int | None
    abort_requested: bool
    reference_duration_s: float
    timestamps: RunTimestamps
    progress: RunProgress | None
    lease_expires_at: datetime | None
    traceability: RunTraceability
    has_result: bool


class RunList(BaseModel):
    items: list[RunRead]
    total: int
    offset: int
    limit: int
