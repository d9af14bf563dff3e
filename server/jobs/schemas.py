"""Pydantic schemas of background jobs."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from fastapi import Query
from pydantic import BaseModel, Field

# Documents ?async=true on endpoints that run a job (service.wants_async reads it, or Prefer: respond-async).
AsyncQuery = Annotated[
    bool, Query(alias="async", description="answer 202 with the job at once instead of waiting for it")
]

JobState = Literal["queued", "running", "succeeded", "failed", "cancelled"]


class JobError(BaseModel):
    status_code: int = Field(description="the HTTP status the synchronous call would have answered")
    detail: Any


class JobRead(BaseModel):
    id: int
    kind: str = Field(description="fit | reference_from_fits | reference_upload")
    state: JobState
    progress: float = Field(ge=0, le=1, description="fraction done, 0..1")
    eta_s: float | None = Field(description="estimated seconds to completion (null: unknown)")
    message: str
    result: dict[str, Any] | None = Field(description="on success: id and url of the created record")
    error: JobError | None
    attempts: int = Field(description="times the job was started (a server restart re-runs it)")
    url: str = Field(description="this job: poll it until state is succeeded, failed or cancelled")
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None


class JobList(BaseModel):
    items: list[JobRead]
    total: int
    offset: int
    limit: int
