"""ORM models of runs (lifecycle, lease, traceability) and their uploaded results."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    CheckConstraint,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
)
from sqlalchemy.orm import Mapped, mapped_column

from server.db import Base, UTCDateTime, utcnow

RUN_STATES = ("queued", "claimed", "running", "completed", "failed", "aborted", "interrupted")
ACTIVE_STATES = ("claimed", "running")
TERMINAL_STATES = ("completed", "failed", "aborted", "interrupted")
CONTROLLER_KINDS = ("adaptive", "backstepping", "pid", "pid-dp")


def _in(values: tuple[str, ...]) -> str:
    return ", ".join(f"'{v}'" for v in values)


class Run(Base):
    """A reference x rig x controller x limits, with lease and timestamps of every transition."""

    __tablename__ = "runs"
    __table_args__ = (
        CheckConstraint(f"state IN ({_in(RUN_STATES)})", name="state"),
        CheckConstraint(f"controller_kind IN ({_in(CONTROLLER_KINDS)})", name="controller_kind"),
        Index("ix_runs_rig_state", "rig_id", "state"),
        Index("ix_runs_campaign_state", "campaign_id", "state"),
        Index("ix_runs_state_lease", "state", "lease_expires_at"),  # the reaper's scan
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    rig_id: Mapped[int] = mapped_column(ForeignKey("rigs.id", ondelete="RESTRICT"))
    reference_id: Mapped[int] = mapped_column(
        ForeignKey("rig_references.id", ondelete="RESTRICT"), index=True
    )
    campaign_id: Mapped[int | None] = mapped_column(
        ForeignKey("campaigns.id", ondelete="SET NULL"), nullable=True
    )
    block_id: Mapped[int | None] = mapped_column(
        ForeignKey("campaign_blocks.id", ondelete="SET NULL"), nullable=True
    )
    repetition: Mapped[int | None] = mapped_column(Integer, nullable=True)  # 1-based within its block

    controller_kind: Mapped[str] = mapped_column(String(20))
    gains: Mapped[dict[str, Any]] = mapped_column(JSON)
    limit_overrides: Mapped[dict[str, Any]] = mapped_column(JSON)
    limits: Mapped[dict[str, Any]] = mapped_column(JSON)  # effective limits, frozen at creation
    priority: Mapped[int] = mapped_column(Integer, default=0)

    state: Mapped[str] = mapped_column(String(16), default="queued")
    terminal_reason: Mapped[str | None] = mapped_column(Text, nullable=True)
    attempt: Mapped[int] = mapped_column(Integer, default=1)
    retry_of_id: Mapped[int | None] = mapped_column(ForeignKey("runs.id", ondelete="SET NULL"), nullable=True)
    retried_by_id: Mapped[int | None] = mapped_column(Integer, nullable=True)
    not_before: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)

    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    claimed_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)

    worker_id: Mapped[int | None] = mapped_column(
        ForeignKey("workers.id", ondelete="SET NULL"), nullable=True
    )
    lease_token: Mapped[str | None] = mapped_column(String(64), nullable=True)
    lease_expires_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    heartbeat_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    abort_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    abort_requested_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    progress: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)

    # traceability, frozen at creation / claim
    reference_duration_s: Mapped[float] = mapped_column(Float)
    fit_id: Mapped[int | None] = mapped_column(Integer, nullable=True)  # front fit
    rear_fit_id: Mapped[int | None] = mapped_column(Integer, nullable=True)
    recording_id: Mapped[int | None] = mapped_column(Integer, nullable=True)
    server_version: Mapped[str] = mapped_column(String(100))
    # which version of the rig's limits `limits` was made from, who set that version, who queued the run
    limits_version: Mapped[int | None] = mapped_column(Integer, nullable=True)
    limits_set_by: Mapped[str | None] = mapped_column(String(300), nullable=True)
    created_by: Mapped[str | None] = mapped_column(String(300), nullable=True)
    worker_software_version: Mapped[str | None] = mapped_column(String(100), nullable=True)


class RunResult(Base):
    """The accepted upload of a run: recorded channels (compressed npz), events, computed report."""

    __tablename__ = "run_results"

    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), primary_key=True)
    status: Mapped[str] = mapped_column(String(16))
    reason: Mapped[str | None] = mapped_column(Text, nullable=True)
    lease_token: Mapped[str] = mapped_column(String(64))
    safety_events: Mapped[list[dict[str, Any]]] = mapped_column(JSON)
    live_metrics: Mapped[dict[str, Any]] = mapped_column(JSON)
    recording_npz: Mapped[bytes] = mapped_column(LargeBinary, deferred=True)  # loaded only for downloads
    recording_bytes: Mapped[int] = mapped_column(Integer)
    recording_sha256: Mapped[str] = mapped_column(String(64))
    report: Mapped[dict[str, Any]] = mapped_column(JSON, deferred=True)
    summary: Mapped[dict[str, Any]] = mapped_column(JSON)  # Table 3 + final estimates, for campaign reports
    # damage at the default count settings (server/fatigue/compute.py), None until first counted
    damage: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True, deferred=True)
    uploaded_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
