"""Stored damage results: one row per subject (recording, reference, run, campaign target) and settings.

No foreign keys on purpose: a stored damage result must never stop a recording, reference or
run from being deleted (the delete checks count rows that point at it). Rows are keyed by the
subject's creation time (and, for recordings, the channels' units), so a re-used id or a
changed unit never reads an old result.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import JSON, Integer, String, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from server.db import Base, UTCDateTime, utcnow


class DamageResult(Base):
    """subject : "recording" | "reference" | "run" | "campaign_target"; key : subject stamp + settings."""

    __tablename__ = "damage_results"
    __table_args__ = (UniqueConstraint("subject", "subject_id", "key"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    subject: Mapped[str] = mapped_column(String(20))
    subject_id: Mapped[int] = mapped_column(Integer, index=True)
    key: Mapped[str] = mapped_column(String(400))
    result: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
