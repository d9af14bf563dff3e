"""ORM model of a rig: identity, kind, geometry, safety limits, simulated plant or UDP link address."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import JSON, CheckConstraint, ForeignKey, Integer, String, UniqueConstraint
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
    limits_version: Mapped[int] = mapped_column(Integer, default=1, server_default="1")


class RigLimitVersion(Base):
    """One version of a rig's safety limits: what they were, who set them, when (never changed)."""

    __tablename__ = "rig_limit_versions"
    __table_args__ = (UniqueConstraint("rig_id", "version", name="uq_rig_limit_versions_version"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    rig_id: Mapped[int] = mapped_column(ForeignKey("rigs.id", ondelete="CASCADE"))
    version: Mapped[int] = mapped_column(Integer)
    limits: Mapped[dict[str, Any]] = mapped_column(JSON)
    set_by: Mapped[str] = mapped_column(String(300))
    set_at: Mapped[datetime] = mapped_column(UTCDateTime())
