"""Recordings logic: store a parsed recording atomically, read, update, delete, load channel samples.

Functions flush but never commit: the caller's session (one per request) commits on success
and rolls back on any error, so a failed store leaves no row behind.
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path, PurePath
from typing import IO, Any, NamedTuple

import numpy as np
from anyio import to_thread
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from roadlab_core.json_safe import json_safe
from roadlab_core.signal.decimate import min_max_envelope
from server.db import new_session, utcnow
from server.errors import BadInput, Conflict, NotFound
from server.fatigue.compute import as_stored_float32, recording_result
from server.jobs.child import call_in_child
from server.kit.dependents import describe, foreign_key_dependents
from server.kit.download import Download
from server.kit.upload import UploadedFile
from server.recordings import codec, export, repository
from server.recordings.models import ChannelData, Recording, RecordingChannel
from server.recordings.parsed import ParsedChannel, ParsedRecording
from server.recordings.quality import channel_quality, summary_stats
from server.recordings.readers import read_recording
from server.recordings.resample import make_uniform
from server.recordings.schemas import (
    RecordingCreate,
    RecordingList,
    RecordingSummary,
    RecordingUpdate,
    SamplesRead,
)
from server.recordings.units import given_conversion, reinterpret_factor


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
    damage: dict[str, Any] | None = None,
) -> Recording:
    """Insert the recording, its channels and their samples (float32 SI) in the caller's transaction.

    ``encoded`` (from :func:`encode_recording`) and ``damage`` (:func:`channels_damage`) may be
    computed beforehand, outside the transaction. Raises Conflict (409, ``existing_id``) for a file whose SHA-256 is already stored.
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
        file_metadata=json_safe(parsed.metadata),
        quality=json_safe(quality),
        duration_s=max(c.duration_s for c in parsed.channels),
        damage=damage,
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
            header_stats=json_safe(ch.header_stats) if ch.header_stats else None,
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


async def upload_recording(session: Session, meta: RecordingCreate, upload: UploadedFile) -> Recording:
    """Parse an uploaded file and store it as a recording; 409 with ``existing_id`` for a re-upload.

    The slow parts run in worker threads. The early duplicate check uses a short session of its
    own: the request's session must not open its transaction (on SQLite: take the write lock)
    before the parsing is done.
    """
    await to_thread.run_sync(lambda: precheck_duplicate(upload.sha256, resample_asked=meta.resample))

    def parse() -> tuple[ParsedRecording, list[list[EncodedChunk]], dict[str, Any]]:
        # In a child process (the jobs' limits): parsing holds the CPU and the GIL for seconds
        # on a large file, and the server's request threads must not wait for it. Linux opens the
        # anonymous spool file through /proc; elsewhere it is parsed in this worker thread.
        path = Path(f"/proc/{os.getpid()}/fd/{upload.file.fileno()}")
        if path.exists():
            return call_in_child(_parse, str(path), upload.filename, meta, what="parsing the upload")
        return _parse(upload.file, upload.filename, meta)

    parsed, encoded, damage = await to_thread.run_sync(parse)
    if meta.name is None:
        meta = meta.model_copy(update={"name": PurePath(upload.filename).stem[:200] or upload.filename})

    def store() -> Recording:
        return create_recording(
            session,
            parsed,
            meta,
            original_filename=upload.filename,
            sha256=upload.sha256,
            size_bytes=upload.size_bytes,
            encoded=encoded,
            damage=damage,
        )

    return await to_thread.run_sync(store)


def _parse(
    source: str | IO[bytes], filename: str, meta: RecordingCreate
) -> tuple[ParsedRecording, list[list[EncodedChunk]], dict[str, Any]]:
    parsed = read_recording(
        source,
        filename,
        sample_rate_hz=meta.sample_rate_hz,
        time_column=meta.time_column,
        units=meta.units,
    )
    if meta.resample or meta.resample_rate_hz:
        parsed = make_uniform(parsed, meta.resample_rate_hz)
    return parsed, encode_recording(parsed), channels_damage(parsed)


def channels_damage(parsed: ParsedRecording) -> dict[str, Any]:
    """Damage of every channel at the default settings (k = 3, 5, 8), counted on the samples as they
    will be stored (float32 SI), so it equals what a later count of the stored recording gives."""
    return recording_result(
        (c.name, c.unit, as_stored_float32(c.samples), c.sample_rate_hz) for c in parsed.channels
    )


def precheck_duplicate(sha256: str, *, resample_asked: bool = False) -> None:
    """409 before any parsing for a file already stored (its own short session). With `resample`
    asked, the answer says how to get a resampled copy of the stored recording."""
    with new_session() as session:
        existing = repository.id_by_sha256(session, sha256)
    if existing is None:
        return
    if resample_asked:
        raise Conflict(
            {
                "message": f"an identical file was already uploaded (recording #{existing}); to resample it, "
                f"POST /api/recordings/{existing}/resample (“Resample” on its page), which stores a "
                "resampled copy as a new recording",
                "existing_id": existing,
                "resample_url": f"/api/recordings/{existing}/resample",
            }
        )
    raise duplicate_conflict(existing)


Progress = Callable[[float, str], None]


@dataclass
class PreparedRecording:
    """A recording parsed and encoded (the CPU work), ready to be stored in one short transaction."""

    parsed: ParsedRecording
    meta: RecordingCreate
    original_filename: str
    sha256: str
    size_bytes: int
    encoded: list[list[EncodedChunk]]
    damage: dict[str, Any] | None = None  # default-settings damage (channels_damage)

    def store(self, session: Session) -> Recording:
        return create_recording(
            session,
            self.parsed,
            self.meta,
            original_filename=self.original_filename,
            sha256=self.sha256,
            size_bytes=self.size_bytes,
            encoded=self.encoded,
            damage=self.damage,
        )


def _encode_with_progress(
    parsed: ParsedRecording, progress: Progress, lo: float, hi: float
) -> list[list[EncodedChunk]]:
    out = []
    n = max(len(parsed.channels), 1)
    for k, ch in enumerate(parsed.channels):
        progress(lo + (hi - lo) * k / n, f"compressing channel {k + 1} of {n} ({ch.name})")
        out.append(encode_channel(ch))
    return out


def prepare_upload(
    file: Any, filename: str, meta: RecordingCreate, sha256: str, size_bytes: int, progress: Progress
) -> PreparedRecording:
    """Parse, convert, check and encode an uploaded file (a background job's compute part)."""
    progress(0.05, f"reading {filename} ({size_bytes / 1e6:.3g} MB)")
    parsed = read_recording(
        file, filename, sample_rate_hz=meta.sample_rate_hz, time_column=meta.time_column, units=meta.units
    )
    if meta.resample or meta.resample_rate_hz:
        progress(0.55, "resampling to a uniform time base")
        parsed = make_uniform(parsed, meta.resample_rate_hz)
    encoded = _encode_with_progress(parsed, progress, 0.6, 0.9)
    if meta.name is None:
        meta = meta.model_copy(update={"name": PurePath(filename).stem[:200] or filename})
    progress(0.9, "counting the damage of every channel (rainflow, k = 3, 5, 8)")
    damage = channels_damage(parsed)
    progress(0.95, "storing")
    return PreparedRecording(parsed, meta, filename, sha256, size_bytes, encoded, damage)


def resampled_sha256(source_sha256: str, rate_hz: float | None) -> str:
    """The identity of a resampled copy: one copy per source and rate (a second request is a 409)."""
    return hashlib.sha256(f"{source_sha256} resampled to {rate_hz!r} Hz".encode()).hexdigest()


def prepare_resample(
    session: Session, recording_id: int, rate_hz: float | None, name: str | None, progress: Progress
) -> PreparedRecording:
    """A uniform copy of a stored recording (irregular channels interpolated at their median rate,
    or every channel brought to `rate_hz`): parsed and encoded, to be stored as a new recording.
    Stored samples are SI already; units, metadata and quality notes of the source are kept."""
    rec = get_recording(session, recording_id)
    if rate_hz is not None and not (math.isfinite(rate_hz) and rate_hz > 0):
        raise BadInput(f"rate_hz must be a positive number of Hz, got {rate_hz!r}")
    sha = resampled_sha256(rec.sha256, rate_hz)
    existing = repository.id_by_sha256(session, sha)
    how = f"to {rate_hz:g} Hz" if rate_hz is not None else "to its median rate"
    if existing is not None:
        raise Conflict(
            {
                "message": f"recording {recording_id} was already resampled {how}: recording #{existing}",
                "existing_id": existing,
            }
        )
    progress(0.05, f"reading the {len(rec.channels)} channels of recording {recording_id}")
    channels = load_recording_channels(session, recording_id)
    source = ParsedRecording(format=rec.format, channels=channels, metadata=dict(rec.file_metadata or {}))
    progress(0.4, f"resampling {how}")
    parsed = make_uniform(source, rate_hz)
    if parsed is source:
        rates = sorted({c.sample_rate_hz for c in rec.channels})
        raise BadInput(
            f"recording {recording_id} has a uniform time base already ({', '.join(f'{r:g}' for r in rates)} Hz): "
            "nothing to resample; give rate_hz for another rate"
        )
    parsed.metadata["resampled_from"] = {"recording_id": recording_id, "rate_hz": rate_hz}
    encoded = _encode_with_progress(parsed, progress, 0.6, 0.9)
    meta = RecordingCreate(
        name=(name or f"{rec.name} (resampled {how})")[:200],
        road_surface=rec.road_surface,
        vehicle=rec.vehicle,
        speed_m_s=rec.speed_m_s,
        sensor_locations=rec.sensor_locations or {},
        notes=rec.notes or "",
        tags=rec.tags or [],
    )
    progress(0.9, "counting the damage of every channel (rainflow, k = 3, 5, 8)")
    damage = channels_damage(parsed)
    progress(0.95, "storing")
    return PreparedRecording(parsed, meta, rec.original_filename, sha, rec.size_bytes, encoded, damage)


def list_recordings(
    session: Session, *, offset: int, limit: int, surface: str | None = None, tag: str | None = None
) -> RecordingList:
    """A page of recordings, newest first (``surface`` case-insensitive, ``tag`` one exact tag)."""
    rows, total = repository.page(session, limit=limit, offset=offset, surface=surface, tag=tag)
    return RecordingList(
        items=[RecordingSummary.model_validate(r, from_attributes=True) for r in rows],
        total=total,
        limit=limit,
        offset=offset,
    )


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


# Tables of this domain: they belong to the recording and are deleted with it.
_OWN_TABLES = ("recordings", "recording_channels", "channel_data")


def delete_recording(session: Session, recording_id: int) -> None:
    """Delete, refused with 409 while fits or anything else refer to the recording."""
    get_recording(session, recording_id)
    deps = foreign_key_dependents(session, "recordings", recording_id, own_tables=_OWN_TABLES)
    if deps:
        raise Conflict(
            {
                "message": f"recording {recording_id} is used by {describe(deps)}; delete those first",
                "dependents": deps,
            }
        )
    repository.delete_recording(session, recording_id)
    session.flush()


def check_channel(session: Session, recording_id: int, channel_name: str) -> None:
    """404 for an unknown recording or channel, from the channel's row alone (no samples read)."""
    _channel_row(session, recording_id, channel_name)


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


def update_channel_unit(
    session: Session, recording_id: int, channel_name: str, unit: str
) -> RecordingChannel:
    """Set the unit a channel was recorded in and convert its stored values to SI again.

    Stored values are ``factor(old unit) * raw``; they become ``factor(new unit) * raw``. The
    change is appended to ``file_metadata["unit_changes"]``, the channel's statistics and
    quality entry are recomputed, and fits of the channel get ``quality["stale"]`` (their
    coefficients were computed from the old values)."""
    row = _channel_row(session, recording_id, channel_name)
    try:
        conv = given_conversion(unit, f"unit of channel {channel_name!r}")
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    factor = reinterpret_factor(row.original_unit, conv)
    old_unit, old_si = row.original_unit, row.unit
    chunks = list(repository.chunks(session, row.id))
    samples, time_s = _decode_chunks(chunks, not row.uniform)
    samples = samples * factor
    peak = float(np.max(np.abs(samples))) if samples.size else 0.0
    if peak > _FLOAT32_MAX:
        raise BadInput(
            f"in {conv.original_unit} channel {channel_name!r} would reach {peak:.3g} (SI), beyond float32"
        )
    for chunk in chunks:
        part = samples[chunk.first_sample : chunk.first_sample + chunk.n_samples]
        chunk.samples = codec.encode(part, codec.SAMPLES_ENCODING)
        chunk.encoding = codec.SAMPLES_ENCODING
    row.unit, row.original_unit, row.unit_known = conv.si_unit, conv.original_unit, True
    row.stats = channel_stats(samples)
    if row.header_stats:
        row.header_stats = {k: v * factor for k, v in row.header_stats.items()}
    rec = row.recording
    parsed = ParsedChannel(
        name=row.name,
        unit=row.unit,
        original_unit=row.original_unit,
        unit_known=True,
        sample_rate_hz=row.sample_rate_hz,
        samples=samples,
        time_s=time_s,
        start_s=row.start_s,
    )
    quality = dict(rec.quality or {})
    entries = list(quality.get("channels") or [])
    fresh = json_safe(asdict(channel_quality(parsed)))
    for i, entry in enumerate(entries):
        if entry.get("name") == row.name:
            entries[i] = fresh
    if entries:
        quality["channels"] = entries
        quality["flags"] = list(dict.fromkeys(f for e in entries for f in e.get("flags", [])))
    rec.quality = quality
    change = {
        "channel": row.name,
        "from_unit": old_unit,
        "from_si_unit": old_si,
        "to_unit": conv.original_unit,
        "si_unit": conv.si_unit,
        "factor_applied": factor,
        "at": utcnow().isoformat(),
    }
    meta = dict(rec.file_metadata or {})
    meta["unit_changes"] = [*meta.get("unit_changes", []), change]
    rec.file_metadata = meta
    rec.damage = None  # counted on the old values: counted again on its next read
    rec.updated_at = utcnow()
    _announce_unit_change(session, recording_id, row.name, change)
    session.flush()
    return row


UnitChangeListener = Callable[[Session, int, str, dict[str, object]], None]
"""listener(session, recording_id, channel_name, change) after a channel's unit was corrected."""

_unit_change_listeners: dict[str, UnitChangeListener] = {}


def on_unit_change(name: str, listener: UnitChangeListener) -> None:
    """Register (or replace) a listener; fits register theirs at app start (recordings never import fits)."""
    _unit_change_listeners[name] = listener


def _announce_unit_change(
    session: Session, recording_id: int, channel_name: str, change: dict[str, object]
) -> None:
    for listener in _unit_change_listeners.values():
        listener(session, recording_id, channel_name, change)


def channel_samples(
    session: Session,
    recording_id: int,
    channel_name: str,
    start_s: float | None,
    end_s: float | None,
    max_points: int,
) -> SamplesRead:
    """A window of one channel, decimated to at most ``max_points`` buckets with a min/max envelope."""
    win = load_window(session, recording_id, channel_name, start_s, end_s)
    env = min_max_envelope(win.t, win.samples, max_points)
    ch = win.channel
    return SamplesRead(
        name=ch.name,
        unit=ch.unit,
        sample_rate_hz=ch.sample_rate_hz,
        start_s=float(win.t[0]) if win.t.size else (start_s or 0.0),
        end_s=float(win.t[-1]) if win.t.size else (end_s or 0.0),
        n_samples=int(win.samples.size),
        decimated=env.decimated,
        t=env.t.tolist(),
        value=env.value.tolist(),
        min=env.min.tolist(),
        max=env.max.tolist(),
    )


def export_recording(
    session: Session, recording_id: int, format: str, names: list[str] | None, rpc3_data_type: str
) -> Download:
    """The stored channels (SI units) as CSV (``t [s]`` + one column per channel, streamed) or RPC III."""
    rec = get_recording(session, recording_id)
    chans = load_recording_channels(session, recording_id, names)
    stem = PurePath(rec.original_filename).stem or f"recording-{recording_id}"
    safe_stem = "".join(c if c.isalnum() or c in "-_." else "_" for c in stem)[:100]
    if format == "csv":
        export.common_time_base(chans)  # refuse before the response starts
        return Download(export.csv_chunks(chans), "text/csv", f"{safe_stem}.csv")
    path = export.write_rpc3(chans, data_type=rpc3_data_type)
    return Download(path, "application/octet-stream", f"{safe_stem}.rsp")
