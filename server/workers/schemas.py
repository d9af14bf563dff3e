"""Pydantic schemas of the worker protocol (docs/worker-protocol.md)."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from server.ids import DbInt, Text
from server.rigs.schemas import PlantValue, RigKind, RigLimits, RigRead
from server.runs.schemas import ControllerSpec, RunProgress, RunRead


class WorkerRegister(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    rig_name: Text = Field(min_length=1, max_length=200)
    rig_kind: RigKind
    hostname: Text = Field(default="", max_length=255)
    pid: DbInt | None = None
    software_version: Text = Field(default="", max_length=100)

    @field_validator("rig_name")
    @classmethod
    def _strip_rig_name(cls, v: str) -> str:
        if not v.strip():  # stripped, as rig names are stored (RigCreate)
            raise ValueError("rig_name must not be blank")
        return v.strip()


class WorkerRegistered(BaseModel):
    worker_id: int
    rig_id: int
    rig: RigRead
    lease_seconds: float
    heartbeat_interval_s: float


class ClaimResponse(BaseModel):
    run: RunRead
    lease_token: str
    lease_expires_at: datetime
    reference_samples_url: str
    controller: ControllerSpec
    limits: RigLimits
    geometry: dict[str, float]
    plant: dict[str, PlantValue] | None
    imperfections: dict[str, PlantValue] | None


class LeaseBody(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    lease_token: str = Field(min_length=1, max_length=64)


class HeartbeatBody(LeaseBody):
    progress: RunProgress | None = None


class HeartbeatResponse(BaseModel):
    lease_expires_at: datetime
    abort_requested: bool


class SafetyEvent(BaseModel):
    """One supervisor trip or warning: code/name from rig_worker.safety.runtime, SI value."""

    model_config = ConfigDict(extra="allow")

    code: int
    name: str
    actuator: int | None = Field(default=None, description="0 front, 1 rear, -1 or null: both / not specific")
    t_s: float | None = None
    value: float | None = None
    message: str = ""


class ResultMeta(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    lease_token: str = Field(min_length=1, max_length=64)
    status: Literal["completed", "failed", "aborted"]
    reason: Text | None = Field(default=None, max_length=4000)
    safety_events: list[SafetyEvent] = Field(default_factory=list)
    live_metrics: dict[str, Any] = Field(default_factory=dict)


class ResultAccepted(BaseModel):
    run_id: int
    state: str
    recording_bytes: int
    duplicate: bool = Field(description="true when this exact upload had already been accepted")
