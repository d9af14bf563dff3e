"""All queries of the recordings domain (no business rules; the service decides)."""

from __future__ import annotations

import json
from collections.abc import Sequence

from sqlalchemy import String, cast, delete, func, select
from sqlalchemy.orm import Session, selectinload

from server.kit import repository as kit
from server.recordings.models import ChannelData, Recording, RecordingChannel


def by_id(session: Session, recording_id: int, *, with_channels: bool = True) -> Recording | None:
    stmt = select(Recording).where(Recording.id == recording_id)
    if with_channels:
        stmt = stmt.options(selectinload(Recording.channels))
    return session.scalars(stmt).one_or_none()


def id_by_sha256(session: Session, sha256: str) -> int | None:
    return session.scalar(select(Recording.id).where(Recording.sha256 == sha256))


def _like_escape(text: str) -> str:
    return text.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")


def page(
    session: Session, *, limit: int, offset: int, surface: str | None = None, tag: str | None = None
) -> tuple[Sequence[Recording], int]:
    """A page of recordings (newest first) and the total matching the filters.

    ``surface`` matches road_surface case-insensitively; ``tag`` matches one element of the
    JSON tag list exactly (portable: the serialised list is searched for the quoted tag).
    """
    stmt = select(Recording)
    if surface:
        stmt = stmt.where(func.lower(Recording.road_surface) == surface.strip().lower())
    if tag:
        pattern = "%" + _like_escape(json.dumps(tag.strip())) + "%"
        stmt = stmt.where(cast(Recording.tags, String).like(pattern, escape="\\"))
    return kit.page(session, stmt, order_by=Recording.id.desc(), offset=offset, limit=limit)


def channel(session: Session, recording_id: int, name: str) -> RecordingChannel | None:
    return session.scalars(
        select(RecordingChannel).where(
            RecordingChannel.recording_id == recording_id, RecordingChannel.name == name
        )
    ).one_or_none()


def chunks(
    session: Session, channel_id: int, first: int | None = None, last: int | None = None
) -> Sequence[ChannelData]:
    """Data chunks of a channel in order; ``first``/``last`` restrict to chunks overlapping [first, last] samples."""
    stmt = select(ChannelData).where(ChannelData.channel_id == channel_id)
    if first is not None:
        stmt = stmt.where(ChannelData.first_sample + ChannelData.n_samples > first)
    if last is not None:
        stmt = stmt.where(ChannelData.first_sample <= last)
    return session.scalars(stmt.order_by(ChannelData.chunk_index)).all()


def delete_recording(session: Session, recording_id: int) -> None:
    """Delete a recording with its channels and data (explicitly, not relying on ON DELETE CASCADE)."""
    channel_ids = select(RecordingChannel.id).where(RecordingChannel.recording_id == recording_id)
    session.execute(delete(ChannelData).where(ChannelData.channel_id.in_(channel_ids)))
    session.execute(delete(RecordingChannel).where(RecordingChannel.recording_id == recording_id))
    session.execute(delete(Recording).where(Recording.id == recording_id))
