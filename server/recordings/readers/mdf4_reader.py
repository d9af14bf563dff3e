"""ASAM MDF reader (.mf4) via asammdf: every numeric, one-dimensional, non-master channel with conversions applied."""

from __future__ import annotations

import contextlib
import gc
import io
import sys
import warnings
from collections.abc import Iterator
from typing import IO, Any

import numpy as np

from server.config import get_settings
from server.errors import BadInput, TooLarge, check_decoded, decoded_too_large
from server.recordings.parsed import ParsedChannel
from server.recordings.readers.common import check_time, make_channel, unique_names
from server.recordings.readers.mdf4_inflate import Inflation, check_stated_sizes, inflation_limit

_MASTER_TYPES = (2, 3)  # cn_type: master / virtual master


def read_mdf(fh: IO[bytes]) -> tuple[list[ParsedChannel], dict[str, Any]]:
    """Parse an MDF file; channels keep their own time base (groups may differ in rate).

    Non-numeric channels (text, byte arrays, structures, value-to-text conversions) are left
    out and listed in ``metadata["skipped_channels"]`` with the reason.
    """
    from asammdf import MDF

    if not isinstance(fh, (io.BytesIO, io.BufferedReader, io.BufferedRandom)):
        # asammdf only takes real files and BytesIO (not e.g. SpooledTemporaryFile)
        fh.seek(0)
        fh = io.BytesIO(fh.read())
    cap = get_settings().max_decoded_bytes
    with inflation_limit(cap) as inflation:  # no inflation asammdf does yields more than the cap
        reason = None
        with _quiet_failed_mdf_cleanup():
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    mdf = MDF(fh)
            except Exception as exc:  # asammdf raises many types on corrupt input
                reason = f"not a readable MDF file: {exc.__class__.__name__}: {exc}"
            if reason is not None:
                gc.collect()
        _refuse_if_exceeded(inflation, cap)
        if reason is not None:
            raise BadInput(reason)
        try:
            _check_decoded_size(mdf)
            check_stated_sizes(mdf, fh)  # the sizes just checked are what the blocks inflate to
            return _channels(mdf, inflation, cap)
        finally:
            mdf.close()


def _refuse_if_exceeded(inflation: Inflation, cap: int) -> None:
    if inflation.exceeded:  # asammdf may have caught the TooLarge: refuse with it here
        raise TooLarge(decoded_too_large("a compressed block of the MDF file", cap + 1, cap))


@contextlib.contextmanager
def _quiet_failed_mdf_cleanup() -> Iterator[None]:
    """A failed ``MDF(...)`` leaves a half-built object whose ``__del__`` raises AttributeError
    when it is freed (at once or by the garbage collector). Swallow exactly that report while
    we free it; every other unraisable exception goes to the previous hook."""
    previous = sys.unraisablehook

    def hook(unraisable: Any) -> None:
        obj = getattr(unraisable, "object", None)
        if isinstance(unraisable.exc_value, AttributeError) and "__del__" in getattr(obj, "__qualname__", ""):
            return
        previous(unraisable)

    sys.unraisablehook = hook
    try:
        yield
    finally:
        sys.unraisablehook = previous


def _check_decoded_size(mdf: Any) -> None:
    """Refuse (413) before any data block is read: the raw record bytes every data group's blocks
    hold once inflated (a DZ block states its original length), and the float64 samples and
    timestamps of its channels (cycles x channels, as declared by the channel groups)."""
    cap = get_settings().max_decoded_bytes
    raw_bytes = 0
    seen: set[int] = set()
    values = 0
    for group in mdf.groups:
        blocks = getattr(group, "data_blocks", None) or []
        if id(blocks) not in seen:  # channel groups of one data group share its blocks
            seen.add(id(blocks))
            raw_bytes += sum(int(getattr(info, "original_size", 0) or 0) for info in blocks)
        cycles = int(getattr(group.channel_group, "cycles_nr", 0) or 0)
        values += cycles * 2 * len(group.channels)  # samples and timestamps, float64 each
    check_decoded(-(-raw_bytes // 8), f"the MDF file's data blocks ({raw_bytes:,} bytes inflated)", cap)
    check_decoded(values, f"the MDF file ({values // 2:,} samples declared over its channels)", cap)


def _channels(mdf: Any, inflation: Inflation, cap: int) -> tuple[list[ParsedChannel], dict[str, Any]]:
    found: list[tuple[str, str, np.ndarray, np.ndarray, int]] = []
    skipped: list[dict[str, Any]] = []
    for gi, group in enumerate(mdf.groups):
        for ci, ch in enumerate(group.channels):
            if ch.channel_type in _MASTER_TYPES:
                continue
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    sig = mdf.get(group=gi, index=ci)
            except Exception as exc:
                _refuse_if_exceeded(inflation, cap)
                skipped.append(
                    {"name": ch.name, "group": gi, "reason": f"unreadable: {exc.__class__.__name__}"}
                )
                continue
            samples = np.asarray(sig.samples)
            if samples.dtype.kind not in "biuf" or samples.ndim != 1:
                skipped.append(
                    {
                        "name": ch.name,
                        "group": gi,
                        "reason": f"not numeric 1-D ({samples.dtype}, ndim {samples.ndim})",
                    }
                )
                continue
            if samples.size < 2:
                skipped.append({"name": ch.name, "group": gi, "reason": f"{samples.size} sample(s)"})
                continue
            found.append(
                (
                    ch.name,
                    sig.unit or "",
                    samples.astype(np.float64),
                    np.asarray(sig.timestamps, np.float64),
                    gi,
                )
            )
    _refuse_if_exceeded(inflation, cap)
    if not found:
        raise BadInput("MDF file has no numeric channels with at least two samples")
    names = unique_names([f[0] for f in found])
    channels = []
    for name, (_, unit, samples, t, _gi) in zip(names, found, strict=True):
        check_time(t)
        channels.append(make_channel(name, unit, samples, time_s=t))
    meta: dict[str, Any] = {
        "mdf_version": str(mdf.version),
        "groups": len(mdf.groups),
        "skipped_channels": skipped,
        "channel_groups": {n: f[4] for n, f in zip(names, found, strict=True)},
    }
    start = getattr(mdf.header, "start_time", None)
    if start is not None:
        meta["start_time"] = start.isoformat()
    return channels, meta
