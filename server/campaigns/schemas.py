"""Pydantic schemas of campaigns: ordered blocks, schedule, progress per block and overall."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from server.ids import BodyId, Text
from server.rigs.schemas import RigLimitOverrides
from server.runs.schemas import ControllerSpec

# Accepted campaign start times (UTC); the scheduler adds durations to them without overflowing.
START_AT_MIN = datetime(2000, 1, 1, tzinfo=UTC)
START_AT_MAX = datetime(9000, 1, 1, tzinfo=UTC)

CampaignState = Literal["active", "paused", "completed", "cancelled"]


class BlockCreate(BaseModel):
    """A reference repeated `repetitions` times, or as often as needed to cover `duration_s`."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    reference_id: BodyId
    repetitions: int | None = Field(default=None, ge=1, le=1_000_000)
    duration_s: float | None = Field(
        default=None, gt=0, le=1e8, description="total run time of the block [s]"
    )
    controller: ControllerSpec = Field(default_factory=ControllerSpec)
    limits: RigLimitOverrides = Field(default_factory=lambda: RigLimitOverrides())

    @model_validator(mode="after")
    def _one_of(self) -> BlockCreate:
        if (self.repetitions is None) == (self.duration_s is None):
            raise ValueError("give exactly one of repetitions or duration_s")
        return self


class CampaignCreate(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: Text = Field(min_length=1, max_length=200)
    rig_id: BodyId
    blocks: list[BlockCreate] = Field(min_length=1, max_length=1000)
    start_at: datetime | None = Field(
        default=None, description="UTC start time; null = as soon as the rig is free"
    )
    priority: int = Field(default=0, ge=-1000, le=1000)

    @field_validator("start_at")
    @classmethod
    def _aware(cls, v: datetime | None) -> datetime | None:
        if v is None:
            return v
        if v.tzinfo is None:
            raise ValueError("start_at must carry a timezone (UTC ISO 8601, e.g. 2026-01-01T22:00:00Z)")
        try:  # 0001-01-01T00:00:00+14:00 is before year 1 in UTC: datetime cannot hold it
            utc = v.astimezone(UTC)
        except OverflowError:
            utc = None
        if utc is None or not START_AT_MIN <= utc <= START_AT_MAX:
            # the schedule adds run durations to start_at: keep far from datetime's year 9999 end
            raise ValueError(
                f"start_at must be between {START_AT_MIN:%Y-%m-%d} and {START_AT_MAX:%Y-%m-%d} UTC"
            )
        return utc


class BlockRead(BaseModel):
    id: int
    position: int = Field(description="0-based order of execution")
    reference_id: int
    repetitions: int
    duration_s: float | None
    reference_duration_s: float
    controller: ControllerSpec
    limits: dict[str, float]
    completed: int
    unsuccessful: int = Field(description="failed, aborted or interrupted runs of this block")
    in_flight: int
    fraction: float
    remaining_s: float


class CampaignProgress(BaseModel):
    runs_total: int
    runs_completed: int
    runs_unsuccessful: int
    fraction: float
    current_run_id: int | None
    current_block_position: int | None
    eta_s: float = Field(description="remaining reference time (rest of the current run included) [s]")
    expected_finish_at: datetime | None = Field(description="null unless the campaign is active")


class CampaignRead(BaseModel):
    id: int
    name: str
    rig_id: int
    priority: int
    start_at: datetime | None
    state: CampaignState
    pause_reason: str | None
    created_at: datetime
    paused_at: datetime | None
    finished_at: datetime | None
    blocks: list[BlockRead]
    progress: CampaignProgress


class CampaignList(BaseModel):
    items: list[CampaignRead]
    total: int
    offset: int
    limit: int
