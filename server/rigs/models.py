"""ORM model of a rig: identity, kind, geometry, safety limits, simulated plant or UDP link address."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import JSON, CheckConstraint, String
from sqlalchemy.orm import Mapped, mapped_column

from server.db import Base, UTCDateTime, utcnow

RIG_KINDS = ("sim", "udp")


class Rig(Base):
    """One road simulator. Geometry and limits are JSON objects validated by `server.rigs.schemas`."""

    __tablename__ = "rigs"
    __table_args__ = (CheckConstraint("kind IN ('sim', 'udp')", name="kind"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    kind: Mapped[str] = mapped_column(String(8))
    description: Mapped[str] = mapped_column(String(2000), default="")
    geometry: Mapped[dict[str, Any]] = mapped_column(JSON)
    limits: Mapped[dict[str, Any]] = mapped_column(JSON)
    plant: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    imperfections: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    link_address: Mapped[str | None] = mapped_column(String(300), nullable=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow, onupdate=utcnow)
