"""Helpers shared by the readers: source handling, SI conversion, finiteness and time-base checks."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import IO

import numpy as np

from server.errors import BadInput
from server.recordings.parsed import ParsedChannel
from server.recordings.quality import TimeQuality, analyse_time
from server.recordings.units import conversion_for

Source = str | os.PathLike[str] | IO[bytes]


@contextlib.contextmanager
def open_binary(source: Source) -> Iterator[IO[bytes]]:
    """Yield a binary, seekable file object positioned at 0 (a path is opened and closed here)."""
    if isinstance(source, (str, os.PathLike)):
        try:
            with Path(source).open("rb") as fh:
                yield fh
        except FileNotFoundError as exc:
            raise BadInput(f"file not found: {source}") from exc
        return
    source.seek(0)
    yield source


def source_size(fh: IO[bytes]) -> int:
    pos = fh.tell()
    fh.seek(0, os.SEEK_END)
    size = fh.tell()
    fh.seek(pos)
    return size


def check_finite(name: str, values: np.ndarray, *, row_offset: int = 0, row_label: str = "sample") -> None:
    """Raise BadInput naming the first NaN/inf (``row_offset`` turns indices into file rows)."""
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.argmax(bad))
        raise BadInput(
            f"{'NaN' if np.isnan(values[i]) else 'infinite value'} at {row_label} {i + row_offset} in channel '{name}'"
        )


def check_time(time_s: np.ndarray, *, row_offset: int = 0, row_label: str = "sample") -> None:
    """Time must be finite and non-decreasing (equal timestamps are allowed and flagged later)."""
    check_finite("time", time_s, row_offset=row_offset, row_label=row_label)
    if time_s.size < 2:
        raise BadInput("need at least two samples per channel")
    back = np.flatnonzero(np.diff(time_s) < 0)
    if back.size:
        i = int(back[0]) + 1
        raise BadInput(
            f"non-monotonic time at {row_label} {i + row_offset}: {float(time_s[i])!r} s after {float(time_s[i - 1])!r} s"
        )
    if time_s[-1] == time_s[0]:
        raise BadInput("all timestamps are equal")


def make_channel(
    name: str,
    unit: str | None,
    values: np.ndarray,
    *,
    sample_rate_hz: float | None = None,
    time_s: np.ndarray | None = None,
    time_quality: TimeQuality | None = None,
    start_s: float = 0.0,
    header_stats: dict[str, float] | None = None,
    row_offset: int = 0,
    row_label: str = "sample",
) -> ParsedChannel:
    """Build an SI channel from raw values in the file's unit.

    ``values`` is converted in place when it is a float64 array that owns its memory (the
    readers pass their own freshly parsed buffers); callers must not reuse it afterwards.

    Exactly one of ``sample_rate_hz`` (uniform) or ``time_s`` (timestamps, seconds) is given.
    Uniform timestamps collapse to a rate; irregular ones are kept. ``time_quality`` may be
    passed when several channels share one time array (it is then analysed once).
    """
    conv = conversion_for(unit)
    raw = np.asarray(values, dtype=np.float64)
    if raw.ndim != 1:
        raise BadInput(f"channel '{name}' is not one-dimensional")
    if raw.size < 2:
        raise BadInput(f"channel '{name}' has {raw.size} sample(s); need at least two")
    check_finite(name, raw, row_offset=row_offset, row_label=row_label)
    if conv.factor != 1.0:
        if raw is values and raw.flags.owndata and raw.flags.writeable:
            raw *= conv.factor  # the reader's own buffer: convert in place, no second copy
            samples = raw
        else:
            samples = raw * conv.factor
    else:
        samples = raw
    stats = {k: v * conv.factor for k, v in header_stats.items()} if header_stats else None
    if time_s is not None:
        if time_s.size != raw.size:
            raise BadInput(f"channel '{name}' has {raw.size} samples but {time_s.size} timestamps")
        tq = time_quality or analyse_time(time_s)
        sample_rate_hz = tq.sample_rate_hz
        start_s = tq.start_s
        if tq.uniform:
            time_s = None
    if sample_rate_hz is None or not np.isfinite(sample_rate_hz) or sample_rate_hz <= 0:
        raise BadInput(f"channel '{name}': sample rate must be a positive number, got {sample_rate_hz!r}")
    return ParsedChannel(
        name=name,
        unit=conv.si_unit,
        original_unit=conv.original_unit,
        unit_known=conv.known,
        sample_rate_hz=float(sample_rate_hz),
        samples=samples,
        time_s=time_s,
        start_s=float(start_s),
        header_stats=stats,
    )


def unique_names(names: list[str]) -> list[str]:
    """Make channel names unique by appending ``#2``, ``#3`` to repeats (order kept)."""
    seen: dict[str, int] = {}
    out = []
    for n in names:
        base = n or "channel"
        k = seen.get(base, 0) + 1
        seen[base] = k
        out.append(base if k == 1 else f"{base}#{k}")
    return out
