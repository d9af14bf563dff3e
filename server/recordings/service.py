"""Recordings logic: store a parsed recording atomically, read, update, delete, load channel samples.

Functions flush but never commit: the caller's session (one per request) commits on success
and rolls back on any error, so a failed store leaves no row behind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from server.db import utcnow
from server.errors import BadInput, Conflict, NotFound
from server.recordings import codec, repository
from server.recordings.dependents import dependents_of
from server.recordings.models import ChannelData, Recording, RecordingChannel
from server.recordings.quality import summary_stats
from server.recordings.readers.types import ParsedChannel, ParsedRecording
from server.recordings.schemas import RecordingCreate, RecordingUpdate


class LoadedChannel(NamedTuple):
    """Samples of a stored channel: ``samples`` (N,) float64 SI, ``time_s`` (N,) seconds or None if uniform."""

    samples: np.ndarray
    sample_rate_hz: float
    unit: str
    time_s: np.ndarray | None


def channel_stats(samples: np.ndarray) -> dict[str, float]:
    """min, max, mean, std (population), rms of (N,) samples, SI (overflow-safe)."""
    return summary_stats(samples)


def duplicate_conflict(existing_id: int) -> Conflict:
    return Conflict({"message": "an identical file was already uploaded", "existing_id": existing_id})


def check_not_duplicate(session: Session, sha256: str) -> None:
    existing = repository.id_by_sha256(session, sha256)
    if existing is not None:
        raise duplicate_conflict(existing)


@dataclass(frozen=True)
class EncodedChunk:
    first_sample: int
    n_samples: int
    samples: bytes
    time_s: bytes | None


def encode_channel(ch: ParsedChannel) -> list[EncodedChunk]:
    """Compress a channel into storage chunks (CPU work; done before the write transaction
    by the upload so the database write lock is held only for the inserts)."""
    step = codec.CHUNK_SAMPLES
    out = []
    for first in range(0, ch.n_samples, step):
        part = ch.samples[first : first + step]
        time_part = ch.time_s[first : first + step] if ch.time_s is not None else None
        out.append(
            EncodedChunk(
                first_sample=first,
                n_samples=int(part.size),
                samples=codec.encode(part, codec.SAMPLES_ENCODING),
                time_s=codec.encode(time_part, codec.TIME_ENCODING) if time_part is not None else None,
            )
        )
    return out


def encode_recording(parsed: ParsedRecording) -> list[list[EncodedChunk]]:
    """Storage chunks of every channel, in channel order."""
    return [encode_channel(ch) for ch in parsed.channels]


def _store_channel_data(session: Session, channel_id: int, chunks: list[EncodedChunk]) -> None:
    for k, chunk in enumerate(chunks):
        session.add(
            ChannelData(
                channel_id=channel_id,
                chunk_index=k,
                first_sample=chunk.first_sample,
                n_samples=chunk.n_samples,
                encoding=codec.SAMPLES_ENCODING,
                samples=chunk.samples,
                time_encoding=codec.TIME_ENCODING if chunk.time_s is not None else None,
                time_s=chunk.time_s,
            )
        )
        session.flush()  # one chunk at a time: rows do not pile up in the session


def create_recording(
    session: Session,
    parsed: ParsedRecording,
    meta: RecordingCreate,
    *,
    original_filename: str,
    sha256: str,
    size_bytes: int,
    encoded: list[list[EncodedChunk]] | None = None,
) -> Recording:
    """Insert the recording, its channels and their samples (float32 SI) in the caller's transaction.

    ``encoded`` (from :func:`encode_recording`) may be computed beforehand, outside the
    transaction. Raises Conflict (409, ``existing_id``) for a file whose SHA-256 is already stored.
    """
    check_not_duplicate(session, sha256)
    _check_channel_text(parsed.channels)
    locations = meta.sensor_locations or {}
    unknown = sorted(set(locations) - {c.name for c in parsed.channels})
    if unknown:
        raise BadInput(f"sensor_locations name channels that are not in the file: {unknown}")
    quality = parsed.quality.to_dict() if parsed.quality else {}
    rec = Recording(
        name=meta.name or original_filename,
        road_surface=meta.road_surface,
        vehicle=meta.vehicle,
        speed_m_s=meta.speed_m_s,
        sensor_locations=locations,
        notes=meta.notes or "",
        tags=meta.tags or [],
        original_filename=original_filename,
        sha256=sha256,
        size_bytes=size_bytes,
        format=parsed.format,
        file_metadata=_json_safe(parsed.metadata),
        quality=_json_safe(quality),
        duration_s=max(c.duration_s for c in parsed.channels),
    )
    session.add(rec)
    try:
        session.flush()
    except IntegrityError:
        session.rollback()
        existing = repository.id_by_sha256(session, sha256)
        if existing is not None:
            raise duplicate_conflict(existing) from None
        raise
    for pos, ch in enumerate(parsed.channels):
        row = RecordingChannel(
            recording_id=rec.id,
            position=pos,
            name=ch.name,
            unit=ch.unit,
            original_unit=ch.original_unit,
            unit_known=ch.unit_known,
            sample_rate_hz=ch.sample_rate_hz,
            n_samples=ch.n_samples,
            start_s=ch.start_s,
            uniform=ch.time_s is None,
            stats=channel_stats(ch.samples),
            header_stats=_json_safe(ch.header_stats) if ch.header_stats else None,
        )
        session.add(row)
        session.flush()
        _store_channel_data(session, row.id, encoded[pos] if encoded is not None else encode_channel(ch))
    session.refresh(rec, attribute_names=["channels"])
    return rec


_NAME_MAX = 200  # recording_channels.name
_UNIT_MAX = 50  # recording_channels.unit / original_unit
_FLOAT32_MAX = float(np.finfo(np.float32).max)  # storage format of the samples


def _check_channel_text(channels: list[ParsedChannel]) -> None:
    """Channel names and units must fit their columns and hold no NUL (PostgreSQL text cannot)."""
    for ch in channels:
        if len(ch.name) > _NAME_MAX:
            raise BadInput(f"channel name longer than {_NAME_MAX} characters: {ch.name[:40]!r}...")
        if len(ch.unit) > _UNIT_MAX or len(ch.original_unit) > _UNIT_MAX:
            raise BadInput(f"unit of channel {ch.name[:40]!r} is longer than {_UNIT_MAX} characters")
        if "\x00" in ch.name or "\x00" in ch.original_unit:
            raise BadInput(f"channel name or unit contains a NUL character: {ch.name[:40]!r}")
        peak = float(np.max(np.abs(ch.samples))) if ch.n_samples else 0.0
        if peak > _FLOAT32_MAX:
            raise BadInput(
                f"channel {ch.name[:40]!r} reaches {peak:.3g} (SI); samples are stored as float32 (|x| <= {_FLOAT32_MAX:.3g})"
            )


def _json_safe(value: object) -> object:
    """Plain JSON: non-finite floats become None, tuples lists, numpy scalars Python numbers."""
    if isinstance(value, dict):
        return {str(k).replace("\x00", ""): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, str):
        return value.replace("\x00", "")  # PostgreSQL JSON cannot hold NUL
    if isinstance(value, (int, float, bool)) or value is None:
        return value
    return str(value).replace("\x00", "")


def get_recording(session: Session, recording_id: int) -> Recording:
    rec = repository.by_id(session, recording_id)
    if rec is None:
        raise NotFound(f"recording {recording_id} not found")
    return rec


def update_recording(session: Session, recording_id: int, changes: RecordingUpdate) -> Recording:
    rec = get_recording(session, recording_id)
    data = changes.model_dump(exclude_unset=True)
    if "sensor_locations" in data and data["sensor_locations"] is not None:
        unknown = sorted(set(data["sensor_locations"]) - {c.name for c in rec.channels})
        if unknown:
            raise BadInput(f"sensor_locations name channels that are not in the recording: {unknown}")
    for key, value in data.items():
        if key == "name" and value is None:
            raise BadInput("name cannot be null")
        if key in ("tags",) and value is None:
            value = []
        if key == "sensor_locations" and value is None:
            value = {}
        if key == "notes" and value is None:
            value = ""
        setattr(rec, key, value)
    rec.updated_at = utcnow()
    session.flush()
    return rec


def delete_recording(session: Session, recording_id: int) -> None:
    """Delete, refused with 409 while fits or anything else refer to the recording."""
    get_recording(session, recording_id)
    deps = dependents_of(session, recording_id)
    if deps:
        listed = ", ".join(f"{n} {label}" for label, n in deps.items())
        raise Conflict(
            {
                "message": f"recording {recording_id} is used by {listed}; delete those first",
                "dependents": deps,
            }
        )
    repository.delete_recording(session, recording_id)
    session.flush()


def _channel_row(session: Session, recording_id: int, channel_name: str) -> RecordingChannel:
    row = repository.channel(session, recording_id, channel_name)
    if row is None:
        if repository.by_id(session, recording_id, with_channels=False) is None:
            raise NotFound(f"recording {recording_id} not found")
        raise NotFound(f"recording {recording_id} has no channel {channel_name!r}")
    return row


def _decode_chunks(
    chunks: list[ChannelData] | tuple[ChannelData, ...], with_time: bool
) -> tuple[np.ndarray, np.ndarray | None]:
    samples = np.concatenate([codec.decode(c.samples, c.encoding) for c in chunks]) if chunks else np.empty(0)
    time_s = None
    if with_time:
        time_s = np.concatenate(
            [codec.decode(c.time_s or b"", c.time_encoding or codec.TIME_ENCODING) for c in chunks]
        )
    return samples, time_s


def load_channel(session: Session, recording_id: int, channel_name: str) -> LoadedChannel:
    """All samples of one channel: (samples float64 SI, sample_rate_hz, unit, time_s or None).

    Raises NotFound (404) for an unknown recording or channel. Samples were stored as float32.
    """
    row = _channel_row(session, recording_id, channel_name)
    samples, time_s = _decode_chunks(list(repository.chunks(session, row.id)), not row.uniform)
    return LoadedChannel(samples, row.sample_rate_hz, row.unit, time_s)


class ChannelWindow(NamedTuple):
    """Samples of a channel between two times: t (N,) seconds from the file's origin, samples (N,) SI."""

    channel: RecordingChannel
    t: np.ndarray
    samples: np.ndarray


# Window times beyond this name no sample of any recording (Unix time stamps are ~1.7e9 s).
MAX_WINDOW_TIME_S = 1e10


def load_window(
    session: Session, recording_id: int, channel_name: str, start_s: float | None, end_s: float | None
) -> ChannelWindow:
    """Samples with start_s <= t <= end_s; for uniform channels only the chunks needed are decoded."""
    row = _channel_row(session, recording_id, channel_name)
    for what, value in (("start", start_s), ("end", end_s)):
        # A time of 1e308 s (or inf) would make an infinite sample index.
        if value is not None and not (math.isfinite(value) and abs(value) <= MAX_WINDOW_TIME_S):
            raise BadInput(f"{what} must be a finite time within +-{MAX_WINDOW_TIME_S:g} s, got {value}")
    if start_s is not None and end_s is not None and end_s < start_s:
        raise BadInput(f"end ({end_s} s) is before start ({start_s} s)")
    if row.uniform:
        rate, t0 = row.sample_rate_hz, row.start_s
        i0 = 0 if start_s is None else max(0, int(np.ceil((start_s - t0) * rate - 1e-9)))
        i1 = (
            row.n_samples - 1
            if end_s is None
            else min(row.n_samples - 1, int(np.floor((end_s - t0) * rate + 1e-9)))
        )
        if i1 < i0:
            return ChannelWindow(row, np.empty(0), np.empty(0))
        chunks = list(repository.chunks(session, row.id, i0, i1))
        samples, _ = _decode_chunks(chunks, False)
        base = chunks[0].first_sample
        samples = samples[i0 - base : i1 - base + 1]
        return ChannelWindow(row, t0 + np.arange(i0, i1 + 1) / rate, samples)
    samples, time_s = _decode_chunks(list(repository.chunks(session, row.id)), True)
    assert time_s is not None
    lo = 0 if start_s is None else int(np.searchsorted(time_s, start_s, side="left"))
    hi = time_s.size if end_s is None else int(np.searchsorted(time_s, end_s, side="right"))
    return ChannelWindow(row, time_s[lo:hi], samples[lo:hi])


def load_recording_channels(
    session: Session, recording_id: int, names: list[str] | None = None
) -> list[ParsedChannel]:
    """Stored channels as ParsedChannel objects (for export), in file order; ``names`` selects a subset."""
    rec = get_recording(session, recording_id)
    rows = rec.channels
    if names:
        missing = sorted(set(names) - {r.name for r in rows})
        if missing:
            raise NotFound(f"recording {recording_id} has no channel(s) {missing}")
        rows = [r for r in rows if r.name in names]
    out = []
    for r in rows:
        samples, time_s = _decode_chunks(list(repository.chunks(session, r.id)), not r.uniform)
        out.append(
            ParsedChannel(
                name=r.name,
                unit=r.unit,
                original_unit=r.original_unit,
                unit_known=r.unit_known,
                sample_rate_hz=r.sample_rate_hz,
                samples=samples,
                time_s=time_s,
                start_s=r.start_s,
            )
        )
    return out
