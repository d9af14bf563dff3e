"""ORM models of the recordings domain: recordings, their channels, and chunked compressed channel data."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    Float,
    ForeignKey,
    Integer,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import Mapped, mapped_column, relationship

from server.db import Base, UTCDateTime, utcnow


class Recording(Base):
    """One field measurement: metadata, the uploaded file's identity and its quality summary."""

    __tablename__ = "recordings"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    road_surface: Mapped[str | None] = mapped_column(String(100), index=True)
    vehicle: Mapped[str | None] = mapped_column(String(200))
    speed_m_s: Mapped[float | None] = mapped_column(Float)
    sensor_locations: Mapped[dict[str, str]] = mapped_column(JSON, default=dict)  # channel name -> location
    notes: Mapped[str] = mapped_column(Text, default="")
    tags: Mapped[list[str]] = mapped_column(JSON, default=list)
    original_filename: Mapped[str] = mapped_column(String(255))
    sha256: Mapped[str] = mapped_column(String(64), unique=True)
    size_bytes: Mapped[int] = mapped_column(BigInteger)
    format: Mapped[str] = mapped_column(String(16))
    file_metadata: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    quality: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    duration_s: Mapped[float] = mapped_column(Float)
    # damage at the default count settings (server/fatigue/compute.py), None until first counted
    damage: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True, deferred=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow, onupdate=utcnow)

    channels: Mapped[list[RecordingChannel]] = relationship(
        back_populates="recording",
        cascade="all, delete-orphan",
        order_by="RecordingChannel.position",
        passive_deletes=True,
    )


class RecordingChannel(Base):
    """Channel header: SI unit, original unit, time base and statistics (SI) of the stored samples."""

    __tablename__ = "recording_channels"
    __table_args__ = (
        UniqueConstraint("recording_id", "name", name="uq_recording_channels_recording_id_name"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    recording_id: Mapped[int] = mapped_column(ForeignKey("recordings.id", ondelete="CASCADE"), index=True)
    position: Mapped[int] = mapped_column(Integer)
    name: Mapped[str] = mapped_column(String(200))
    unit: Mapped[str] = mapped_column(String(50))
    original_unit: Mapped[str] = mapped_column(String(50))
    unit_known: Mapped[bool] = mapped_column(Boolean)
    sample_rate_hz: Mapped[float] = mapped_column(Float)
    n_samples: Mapped[int] = mapped_column(Integer)
    start_s: Mapped[float] = mapped_column(Float, default=0.0)
    uniform: Mapped[bool] = mapped_column(Boolean)  # False: per-sample timestamps are stored
    stats: Mapped[dict[str, float]] = mapped_column(JSON)  # min/max/mean/std/rms in SI
    header_stats: Mapped[dict[str, float] | None] = mapped_column(JSON, nullable=True)

    recording: Mapped[Recording] = relationship(back_populates="channels")


class ChannelData(Base):
    """Samples of one channel, in chunks of up to CHUNK_SAMPLES (float32 SI; float64 timestamps if irregular)."""

    __tablename__ = "channel_data"

    channel_id: Mapped[int] = mapped_column(
        ForeignKey("recording_channels.id", ondelete="CASCADE"), primary_key=True
    )
    chunk_index: Mapped[int] = mapped_column(Integer, primary_key=True)
    first_sample: Mapped[int] = mapped_column(Integer)
    n_samples: Mapped[int] = mapped_column(Integer)
    encoding: Mapped[str] = mapped_column(String(32))
    samples: Mapped[bytes] = mapped_column(LargeBinary)
    time_encoding: Mapped[str | None] = mapped_column(String(32), nullable=True)
    time_s: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True)
