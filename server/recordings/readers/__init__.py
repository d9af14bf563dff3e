"""Recording readers: one entry point, :func:`read_recording`, for CSV/TSV, RPC III, MDF4 and MATLAB files.

Pure (no web, no database): the API upload, the ``roadlab fit`` CLI and the tests use it.
"""

from __future__ import annotations

import os
from pathlib import PurePath
from typing import IO

from server.errors import BadInput, UnsupportedMedia
from server.recordings.quality import QualitySummary, assess_quality
from server.recordings.readers.common import Source, open_binary, source_size
from server.recordings.readers.types import ParsedChannel, ParsedRecording

__all__ = [
    "ParsedChannel",
    "ParsedRecording",
    "QualitySummary",
    "detect_format",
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
) -> ParsedRecording:
    """Read a recording file into SI channels with a quality summary.

    Parameters
    ----------
    source : path, or a seekable binary file object (e.g. an upload's temp file).
    filename : the file's name (only its extension is used; it never becomes a path).
    sample_rate_hz : sample rate [Hz] for CSV/MAT files without a time column.
    time_column : CSV column / MAT variable holding time (default: recognised by name).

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
        if fmt == "csv":
            from server.recordings.readers.csv_reader import read_csv

            channels, meta = read_csv(fh, sample_rate_hz=sample_rate_hz, time_column=time_column)
        elif fmt == "rpc3":
            from server.recordings.readers.rpc3_reader import read_rpc3

            channels, meta = read_rpc3(fh)
        elif fmt == "mdf4":
            from server.recordings.readers.mdf4_reader import read_mdf

            channels, meta = read_mdf(fh)
        else:
            from server.recordings.readers.mat_reader import read_mat

            channels, meta = read_mat(fh, sample_rate_hz=sample_rate_hz, time_column=time_column)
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
