"""ORM model of the references domain: table `rig_references` ("references" is an SQL keyword)."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import JSON, Float, ForeignKey, Integer, LargeBinary, String
from sqlalchemy.orm import Mapped, mapped_column

from server.db import Base, UTCDateTime, utcnow


class RigReference(Base):
    """A shaped, rig-safe reference; deterministic from the stored sources and parameters.

    kind : "fits" (front_fit_id, rear_fit_id or a rear delay) or "upload" (samples_npz)
    rear_delay_s : rear actuator delay relative to the front [s] (0 for two fits)
    envelope : ``RigEnvelope.to_dict()``; options : the shaping options asked for
    parameters : ``ShapedReference.parameters()`` (window, removed means, scale, fade)
    usage : ``ReferenceUsage.to_dict()`` (peaks vs limits, on a dense grid)
    samples_npz : uploads only: np.savez with t_s (N,) [s], x_m (N, 2) [m]
    """

    __tablename__ = "rig_references"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    kind: Mapped[str] = mapped_column(String(16))
    front_fit_id: Mapped[int | None] = mapped_column(
        ForeignKey("fits.id", ondelete="RESTRICT"), index=True, nullable=True
    )
    rear_fit_id: Mapped[int | None] = mapped_column(
        ForeignKey("fits.id", ondelete="RESTRICT"), index=True, nullable=True
    )
    rear_delay_s: Mapped[float] = mapped_column(Float)
    speed_m_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    envelope: Mapped[dict[str, Any]] = mapped_column(JSON)
    options: Mapped[dict[str, Any]] = mapped_column(JSON)
    parameters: Mapped[dict[str, Any]] = mapped_column(JSON)
    usage: Mapped[dict[str, Any]] = mapped_column(JSON)
    duration_s: Mapped[float] = mapped_column(Float)
    bandwidth_hz: Mapped[float | None] = mapped_column(Float, nullable=True)
    source_filename: Mapped[str | None] = mapped_column(String(255), nullable=True)
    samples_npz: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True, deferred=True)
    # damage at the default count settings (server/fatigue/compute.py), None until first counted
    damage: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True, deferred=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
