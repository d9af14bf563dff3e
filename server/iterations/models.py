"""ORM models of drive iterations: the record (target, settings, FRF, outcome) and its steps (one run each)."""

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

ITERATION_STATES = ("queued", "identifying", "iterating", "completed", "stopped", "failed", "aborted")
ACTIVE_STATES = ("queued", "identifying", "iterating")
STEP_KINDS = ("probe", "identification", "drive")


def _in(values: tuple[str, ...]) -> str:
    return ", ".join(f"'{v}'" for v in values)


class DriveIteration(Base):
    """One drive iteration on a rig.

    channel_map : {rig response channel: recording channel}, e.g. {"axle_front_acc": "acc_front"}
    settings : `IterationSettingsIn` as given (band, alpha, first level, limits share, stop targets, ...)
    state : queued -> identifying -> iterating -> completed (every target met) | stopped (a stop rule
        without every target: the iteration limit, no improvement) | failed | aborted
    target_npz : np.savez with target (N, p) [m/s^2] at the loop rate, written by the first step
    frf_npz : the merged FRF's spectral matrices (`roadlab_core.iteration.frf` fields), re-estimated
        after every run; npz in a deferred column like the other arrays (references, run results)
    final_reference_id : the best drive's reference (a displacement table), once the iteration ended
    job_id : the job computing the next step (None while a run is queued or playing)
    """

    __tablename__ = "drive_iterations"
    __table_args__ = (CheckConstraint(f"state IN ({_in(ITERATION_STATES)})", name="state"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    rig_id: Mapped[int] = mapped_column(ForeignKey("rigs.id", ondelete="RESTRICT"), index=True)
    recording_id: Mapped[int] = mapped_column(ForeignKey("recordings.id", ondelete="RESTRICT"), index=True)
    channel_map: Mapped[dict[str, str]] = mapped_column(JSON)
    start_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    end_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    controller_kind: Mapped[str] = mapped_column(String(20))
    gains: Mapped[dict[str, Any]] = mapped_column(JSON)
    settings: Mapped[dict[str, Any]] = mapped_column(JSON)
    state: Mapped[str] = mapped_column(String(16), default="queued")
    message: Mapped[str] = mapped_column(String(500), default="")
    stop_reason: Mapped[str | None] = mapped_column(Text, nullable=True)
    converged: Mapped[bool] = mapped_column(Boolean, default=False)
    unmet: Mapped[list[str] | None] = mapped_column(JSON, nullable=True)
    best_index: Mapped[int | None] = mapped_column(Integer, nullable=True)
    identification: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    target_npz: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True, deferred=True)
    frf_npz: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True, deferred=True)
    final_reference_id: Mapped[int | None] = mapped_column(
        ForeignKey("rig_references.id", ondelete="SET NULL"), nullable=True
    )
    job_id: Mapped[int | None] = mapped_column(Integer, nullable=True)
    created_by: Mapped[str | None] = mapped_column(String(300), nullable=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)


class DriveIterationStep(Base):
    """One run of an iteration: the probe, the identification, or drive `drive_index` (0 = the first drive).

    drive_npz : the drive (N, 2) about mid-stroke [m] at the loop rate (the run plays its shaped reference)
    response_npz : the run's response channels (N, p) [m/s^2], once it completed
    scores : per channel `ChannelScores.to_dict()` (drives only)
    """

    __tablename__ = "drive_iteration_steps"
    __table_args__ = (
        CheckConstraint(f"kind IN ({_in(STEP_KINDS)})", name="kind"),
        Index("ix_drive_iteration_steps_iteration", "iteration_id", "position"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    iteration_id: Mapped[int] = mapped_column(ForeignKey("drive_iterations.id", ondelete="CASCADE"))
    position: Mapped[int] = mapped_column(Integer)  # 0 probe, 1 identification, 2 + drive index
    kind: Mapped[str] = mapped_column(String(16))
    drive_index: Mapped[int | None] = mapped_column(
        Integer, nullable=True
    )  # drives: 0 first drive, k the k-th update
    reference_id: Mapped[int | None] = mapped_column(
        ForeignKey("rig_references.id", ondelete="SET NULL"), nullable=True
    )
    run_id: Mapped[int | None] = mapped_column(
        ForeignKey("runs.id", ondelete="SET NULL"), nullable=True, index=True
    )
    gain: Mapped[float | None] = mapped_column(Float, nullable=True)
    limited_by: Mapped[str | None] = mapped_column(String(200), nullable=True)
    noise_rms_m: Mapped[list[float] | None] = mapped_column(JSON, nullable=True)
    scores: Mapped[list[dict[str, Any]] | None] = mapped_column(JSON, nullable=True)
    worst_rms_error: Mapped[float | None] = mapped_column(Float, nullable=True)
    drive_npz: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True, deferred=True)
    response_npz: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True, deferred=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
