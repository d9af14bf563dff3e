"""Recording readers: one entry point, :func:`read_recording`, for CSV/TSV, RPC III, MDF4 and MATLAB files.

Pure (no web, no database): the API upload, the ``roadlab fit`` CLI and the tests use it.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from pathlib import PurePath
from typing import IO, Any

from server.errors import BadInput, UnsupportedMedia
from server.recordings.parsed import ParsedChannel, ParsedRecording
from server.recordings.quality import QualitySummary, assess_quality
from server.recordings.readers.common import Source, open_binary, source_size
from server.recordings.units import given_conversion, reinterpret_factor

__all__ = [
    "ParsedChannel",
    "ParsedRecording",
    "QualitySummary",
    "detect_format",
    "pick_channel",
    "read_recording",
    "SUPPORTED_EXTENSIONS",
]

SUPPORTED_EXTENSIONS = {
    ".csv": "csv",
    ".tsv": "csv",
    ".txt": "csv",
    ".rsp": "rpc3",
    ".tim": "rpc3",
    ".drv": "rpc3",
    ".rpc": "rpc3",
    ".rpc3": "rpc3",
    ".mf4": "mdf4",
    ".mdf": "mdf4",
    ".mat": "mat",
}


def detect_format(head: bytes, filename: str) -> str:
    """Format from the file's magic bytes, else from the file name's extension (415 if neither)."""
    if head.startswith(b"MDF     ") or head.startswith(b"UnFinMF "):
        return "mdf4"
    if head.startswith(b"FORMAT") and len(head) >= 128:
        return "rpc3"
    if head.startswith(b"MATLAB 5.0 MAT-file") or head.startswith(b"MATLAB 7.3 MAT-file"):
        return "mat"
    ext = os.path.splitext(PurePath(filename).name)[1].lower()
    fmt = SUPPORTED_EXTENSIONS.get(ext)
    if fmt is None:
        raise UnsupportedMedia(
            f"unknown recording format for {PurePath(filename).name!r}; supported: "
            + ", ".join(sorted(SUPPORTED_EXTENSIONS))
        )
    return fmt


def read_recording(
    source: Source | IO[bytes],
    filename: str,
    *,
    sample_rate_hz: float | None = None,
    time_column: str | None = None,
    units: Mapping[str, str] | None = None,
) -> ParsedRecording:
    """Read a recording file into SI channels with a quality summary.

    Parameters
    ----------
    source : path, or a seekable binary file object (e.g. an upload's temp file).
    filename : the file's name (only its extension is used; it never becomes a path).
    sample_rate_hz : sample rate [Hz] for CSV/MAT files without a time column.
    time_column : CSV column / MAT variable holding time (default: recognised by name).
    units : channel name -> unit for channels whose file gives none (or a wrong one); the key
        ``"*"`` applies to every channel the file gives no unit for. Converted to SI like a
        unit found in the file; recorded in the metadata as ``units_given``.

    Raises
    ------
    BadInput (422) with a specific reason; UnsupportedMedia (415) for an unknown format.
    """
    if sample_rate_hz is not None and not (sample_rate_hz > 0 and sample_rate_hz < 1e9):
        raise BadInput(f"sample rate must be a positive number of Hz, got {sample_rate_hz!r}")
    with open_binary(source) as fh:
        if source_size(fh) == 0:
            raise BadInput("empty file")
        head = fh.read(256)
        fh.seek(0)
        fmt = detect_format(head, filename)
        # Each format's reader is imported when a file of it arrives: asammdf and scipy.io are slow
        # to import, and a CSV upload or `roadlab fit file.csv` should not pay for them.
        if fmt == "csv":
            from server.recordings.readers.csv_reader import read_csv

            channels, meta = read_csv(fh, sample_rate_hz=sample_rate_hz, time_column=time_column)
        elif fmt == "rpc3":
            from server.recordings.readers.rpc3_reader import read_rpc3

            channels, meta = read_rpc3(fh)
        elif fmt == "mdf4":
            # imported when an MDF4 file comes: asammdf is slow to import
            from server.recordings.readers.mdf4_reader import read_mdf

            channels, meta = read_mdf(fh)
        else:
            # imported when a MAT file comes: scipy.io is slow to import
            from server.recordings.readers.mat_reader import read_mat

            channels, meta = read_mat(fh, sample_rate_hz=sample_rate_hz, time_column=time_column)
    if units:
        channels, given = apply_units(channels, units)
        meta = {**meta, "units_given": given}
    notes: list[str] = []
    flags: list[str] = []
    if meta.get("padding_stripped_points"):
        flags.append("padding_stripped")
        notes.append(
            f"{meta['padding_stripped_points']} trailing points that repeat the final value of every channel "
            f"(padding of the last frame) were stripped; the header statistics cover all {meta['header_points']} points"
        )
    quality = assess_quality(channels, notes=tuple(notes), flags=tuple(flags))
    return ParsedRecording(format=fmt, channels=channels, metadata=meta, quality=quality)


def pick_channel(channels: list[ParsedChannel], name: str | None) -> ParsedChannel:
    """The channel called ``name`` (the first one when ``name`` is None); BadInput names the others."""
    if not channels:
        raise BadInput("the file holds no channels")
    if name is None:
        return channels[0]
    for ch in channels:
        if ch.name == name:
            return ch
    raise BadInput(f"no channel {name!r}; the file has: {', '.join(ch.name for ch in channels)}")


def apply_units(
    channels: list[ParsedChannel], units: Mapping[str, str]
) -> tuple[list[ParsedChannel], list[dict[str, Any]]]:
    """Channels with the given units applied (values converted to SI), and what was applied.

    Raises BadInput for a name that is not a channel or a unit that cannot be converted."""
    names = {c.name for c in channels}
    missing = sorted(k for k in units if k != "*" and k not in names)
    if missing:
        raise BadInput(
            f"units name channels that are not in the file: {missing}; channels are {sorted(names)}"
        )
    out: list[ParsedChannel] = []
    given: list[dict[str, Any]] = []
    for ch in channels:
        unit = units.get(ch.name)
        if unit is None and not ch.original_unit:
            unit = units.get("*")
        if unit is None or not unit.strip():
            out.append(ch)
            continue
        try:
            conv = given_conversion(unit, f"units[{ch.name!r}]")
        except ValueError as exc:
            raise BadInput(str(exc)) from None
        factor = reinterpret_factor(ch.original_unit, conv)
        stats = {k: v * factor for k, v in ch.header_stats.items()} if ch.header_stats else None
        out.append(
            dataclasses.replace(
                ch,
                unit=conv.si_unit,
                original_unit=conv.original_unit,
                unit_known=True,
                samples=ch.samples * factor if factor != 1.0 else ch.samples,
                header_stats=stats,
            )
        )
        given.append(
            {
                "channel": ch.name,
                "unit": conv.original_unit,
                "si_unit": conv.si_unit,
                "factor": conv.factor,
                "file_unit": ch.original_unit,
            }
        )
    return out, given
