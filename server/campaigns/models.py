"""ORM models of campaigns and their ordered blocks."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import JSON, CheckConstraint, Float, ForeignKey, Integer, String, Text, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from server.db import Base, UTCDateTime, utcnow

CAMPAIGN_STATES = ("active", "paused", "completed", "cancelled")


class Campaign(Base):
    __tablename__ = "campaigns"
    __table_args__ = (
        CheckConstraint("state IN ('active', 'paused', 'completed', 'cancelled')", name="state"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    rig_id: Mapped[int] = mapped_column(ForeignKey("rigs.id", ondelete="RESTRICT"), index=True)
    priority: Mapped[int] = mapped_column(Integer, default=0)
    start_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    state: Mapped[str] = mapped_column(String(16), default="active")
    pause_reason: Mapped[str | None] = mapped_column(Text, nullable=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    paused_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)


class CampaignBlock(Base):
    """One block: a reference repeated `repetitions` times (from a count or a total duration)."""

    __tablename__ = "campaign_blocks"
    __table_args__ = (UniqueConstraint("campaign_id", "position", name="uq_campaign_blocks_position"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id", ondelete="CASCADE"), index=True)
    position: Mapped[int] = mapped_column(Integer)  # 0-based order
    reference_id: Mapped[int] = mapped_column(ForeignKey("rig_references.id", ondelete="RESTRICT"))
    repetitions: Mapped[int] = mapped_column(Integer)
    duration_s: Mapped[float | None] = mapped_column(Float, nullable=True)  # as requested, if given
    reference_duration_s: Mapped[float] = mapped_column(Float)
    controller_kind: Mapped[str] = mapped_column(String(20))
    gains: Mapped[dict[str, Any]] = mapped_column(JSON)
    limit_overrides: Mapped[dict[str, Any]] = mapped_column(JSON)
