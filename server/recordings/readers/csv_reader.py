"""Streaming CSV/TSV reader: sniffed delimiter, header units, time column (s, ms, unix epoch) or a given rate.

The file is parsed in text chunks of CHUNK_CHARS with ``numpy.loadtxt`` (C speed) into
pre-sized float64 column arrays that grow geometrically only if the size estimate was short,
so the peak memory is about the final arrays plus one chunk. When a chunk fails to parse,
a slow line-by-line pass over just that chunk names the exact line, column and reason.
"""

from __future__ import annotations

import codecs
import csv
import io
import re
import warnings
from dataclasses import dataclass
from typing import IO, Any

import numpy as np

from server.config import get_settings
from server.errors import BadInput, TooLarge, decoded_too_large
from server.recordings.parsed import ParsedChannel
from server.recordings.quality import analyse_time
from server.recordings.readers.common import check_time, make_channel, source_size, unique_names
from server.recordings.readers.timebase import is_time_name, time_to_seconds
from server.recordings.units import split_header

CHUNK_CHARS = 1024 * 1024  # text parsed per loadtxt call (bigger chunks: more memory, no faster)
MAX_LINE_CHARS = 1024 * 1024  # a longer line is refused (hostile or not a CSV)
MAX_COLUMNS = 4096
_DECIMAL_COMMA = re.compile(r"^\s*\"?[-+]?\d+,\d+")
SNIFF_LINES = 50
DELIMITERS = (",", ";", "\t", "|")


@dataclass(frozen=True)
class _Layout:
    delimiter: str | None  # None = runs of whitespace
    names: list[str]
    units: list[str | None]
    header_line: int | None  # 1-based; None when the file has no header
    first_data_line: int
    usecols: list[int]
    n_fields: int  # fields per line including a trailing empty one
    decimal_comma: bool
    skipped: tuple[dict[str, Any], ...] = ()  # text columns: {"name", "column", "example"}


def _sniff_encoding(fh: IO[bytes]) -> str:
    fh.seek(0)
    head = fh.read(65536)
    fh.seek(0)
    if not head:
        raise BadInput("empty file")
    if head.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        raise BadInput("CSV is UTF-16 encoded; save it as UTF-8")
    if b"\x00" in head:
        raise BadInput("CSV contains NUL bytes: this is binary data, not text")
    try:
        codecs.getincrementaldecoder("utf-8")().decode(head, final=False)
        return "utf-8-sig"
    except UnicodeDecodeError:
        return "latin-1"


def _split(line: str, delimiter: str | None) -> list[str]:
    """Fields of one line; quotes as in RFC 4180; raises csv.Error on unterminated quotes."""
    if delimiter is None:
        return line.split()
    return next(csv.reader([line], delimiter=delimiter, quotechar='"', strict=True), [])


def _is_number(text: str, decimal_comma: bool = False) -> bool:
    t = text.strip().strip('"').strip()
    if decimal_comma:
        t = t.replace(",", ".")
    try:
        float(t)
    except ValueError:
        return False
    return True


def _read_head_lines(text: io.TextIOWrapper) -> tuple[list[tuple[int, str]], str | None]:
    """Up to SNIFF_LINES non-blank, non-comment lines with their 1-based line numbers, and the
    delimiter of an Excel ``sep=;`` line before the header (None if there is none)."""
    out: list[tuple[int, str]] = []
    forced: str | None = None
    lineno = 0
    while len(out) < SNIFF_LINES:
        line = text.readline(MAX_LINE_CHARS + 1)
        if not line:
            break
        lineno += 1
        if len(line) > MAX_LINE_CHARS:
            raise BadInput(f"line {lineno} is longer than {MAX_LINE_CHARS} characters")
        stripped = line.strip()
        if not stripped or (not out and stripped.startswith(("#", "//"))):
            continue
        sep = line.rstrip("\r\n")
        if not out and forced is None and len(sep) == 5 and sep.lower().startswith("sep="):
            forced = sep[4]
            continue
        out.append((lineno, line.rstrip("\r\n")))
    return out, forced


def _sniff_layout(lines: list[tuple[int, str]], forced: str | None = None) -> _Layout:
    if not lines:
        raise BadInput("empty file: no header and no data")
    header_no, header = lines[0]
    data = lines[1:] or lines[:1]
    best: tuple[str | None, int] | None = None
    for delim in (forced,) if forced is not None else (*DELIMITERS, None):
        try:
            counts = {len(_split(line, delim)) for _, line in lines}
        except csv.Error:
            continue
        if len(counts) == 1 and (n := counts.pop()) > 1 and (best is None or n > best[1]):
            best = (delim, n)
            if delim is not None:
                break  # an explicit delimiter that splits every line consistently wins
    if best is None:
        # one column, or inconsistent rows: pick what splits the header like the first data row
        delim = forced or next((d for d in DELIMITERS if d in header), ",")
        for no, line in lines:
            try:
                _split(line, delim)
            except csv.Error:
                raise BadInput(f"unterminated quote or stray quote character at line {no}") from None
        best = (delim, len(_split(header, delim)))
    delimiter = best[0]
    fields = _split(header, delimiter)
    if len(fields) > MAX_COLUMNS:
        raise BadInput(f"{len(fields)} columns; at most {MAX_COLUMNS} are accepted")
    decimal_comma = delimiter in (";", "\t", "|") and any(
        _DECIMAL_COMMA.match(f) for _, line in data[:5] for f in _split(line, delimiter)
    )
    has_header = not all(_is_number(f, decimal_comma) for f in fields if f.strip())
    usecols = list(range(len(fields)))
    if fields and not fields[-1].strip() and len(fields) > 1:
        usecols = usecols[:-1]  # trailing delimiter on every line
    if has_header:
        split = [split_header(fields[i]) for i in usecols]
        names = unique_names([s.name or f"column_{i + 1}" for i, s in zip(usecols, split, strict=True)])
        units = [s.unit for s in split]
        text_cols = _text_columns([line for _, line in lines[1:]], delimiter, usecols, decimal_comma)
        skipped = tuple(
            {"name": names[j], "column": usecols[j] + 1, "reason": "text", "example": example}
            for j, example in text_cols.items()
        )
        keep = [j for j in range(len(usecols)) if j not in text_cols]
        if not keep:
            raise BadInput(
                f"no numeric column: every column holds text ({', '.join(names)}); a recording needs numbers"
            )
        return _Layout(
            delimiter,
            [names[j] for j in keep],
            [units[j] for j in keep],
            header_no,
            header_no + 1,
            [usecols[j] for j in keep],
            len(fields),
            decimal_comma,
            skipped,
        )
    names = [f"column_{i + 1}" for i in usecols]
    return _Layout(
        delimiter, names, [None] * len(usecols), None, header_no, usecols, len(fields), decimal_comma
    )


def _text_columns(
    data_lines: list[str], delimiter: str | None, usecols: list[int], decimal_comma: bool
) -> dict[int, str]:
    """Columns (index into usecols -> an example value) whose every non-empty value in the sniffed
    data lines is text (a device id, a label). Such columns are skipped, not parsed; a column
    that is numeric in the first lines and has a text value further down is still refused."""
    if not data_lines:
        return {}
    out: dict[int, str] = {}
    rows = [_split(line, delimiter) for line in data_lines]
    for j, col in enumerate(usecols):
        values = [r[col].strip().strip('"').strip() for r in rows if col < len(r)]
        values = [v for v in values if v]
        if values and not any(_is_number(v, decimal_comma) for v in values):
            out[j] = values[0][:40]
    return out


class _Columns:
    """Pre-sized float64 column arrays that grow by 1.5x when the estimate falls short."""

    def __init__(self, n_cols: int, capacity: int) -> None:
        self.cols = [np.empty(max(capacity, 16)) for _ in range(n_cols)]
        self.n = 0

    def append(self, block: np.ndarray) -> None:
        rows = block.shape[0]
        need = self.n + rows
        if need > self.cols[0].size:
            new_cap = max(need, int(self.cols[0].size * 1.5))
            for c in self.cols:
                c.resize(new_cap, refcheck=False)
        for j, c in enumerate(self.cols):
            c[self.n : need] = block[:, j]
        self.n = need

    def finish(self) -> list[np.ndarray]:
        for c in self.cols:
            c.resize(self.n, refcheck=False)
        return self.cols


def _diagnose(chunk: str, first_line: int, layout: _Layout) -> BadInput:
    """Slow, exact explanation of why a chunk did not parse (line and column are 1-based)."""
    for k, line in enumerate(chunk.split("\n")):
        lineno = first_line + k
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        try:
            fields = _split(line.rstrip("\r"), layout.delimiter)
        except csv.Error:
            return BadInput(f"unterminated quote or stray quote character at line {lineno}")
        if len(fields) != layout.n_fields:
            return BadInput(f"line {lineno} has {len(fields)} fields, expected {layout.n_fields}")
        for j, col in enumerate(layout.usecols):
            text = fields[col].strip().strip('"').strip()
            if layout.decimal_comma:
                text = text.replace(",", ".")
            if not text:
                return BadInput(f"empty value at line {lineno}, column {col + 1} ('{layout.names[j]}')")
            try:
                float(text)
            except ValueError:
                shown = text if len(text) <= 40 else text[:37] + "..."
                return BadInput(
                    f"unparseable number {shown!r} at line {lineno}, column {col + 1} ('{layout.names[j]}')"
                )
    return BadInput(
        f"could not parse the data between lines {first_line} and {first_line + chunk.count(chr(10))}"
    )


def _data_line_number(chunk: str, first_line: int, index: int) -> int:
    """1-based file line of the index-th data line (0-based) in a chunk."""
    k = -1
    for offset, line in enumerate(chunk.split("\n")):
        s = line.strip()
        if s and not s.startswith("#"):
            k += 1
            if k == index:
                return first_line + offset
    return first_line


def _parse_chunk(chunk: str, first_line: int, layout: _Layout) -> np.ndarray:
    text = chunk.replace(",", ".") if layout.decimal_comma else chunk
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data": a comment-only chunk
            block = np.loadtxt(
                io.StringIO(text),
                delimiter=layout.delimiter,
                quotechar='"' if layout.delimiter is not None else None,
                comments="#",
                usecols=layout.usecols if len(layout.usecols) != layout.n_fields else None,
                dtype=np.float64,
                ndmin=2,
            )
    except (ValueError, IndexError) as exc:
        raise _diagnose(chunk, first_line, layout) from exc
    if block.size == 0:
        return np.empty((0, len(layout.usecols)))
    if block.shape[1] != len(layout.usecols):
        raise _diagnose(chunk, first_line, layout)
    bad = ~np.isfinite(block)
    if bad.any():
        row, col = (int(v) for v in np.argwhere(bad)[0])
        what = "NaN" if np.isnan(block[row, col]) else "infinite value"
        line = _data_line_number(chunk, first_line, row)
        raise BadInput(f"{what} at line {line}, column {layout.usecols[col] + 1} ('{layout.names[col]}')")
    return block


def _time_column_index(layout: _Layout, time_column: str | None) -> int | None:
    if time_column is not None:
        for j, name in enumerate(layout.names):
            if name == time_column or name.lower() == time_column.lower():
                return j
        raise BadInput(f"time column {time_column!r} not found; columns are {layout.names}")
    for j, name in enumerate(layout.names):
        if is_time_name(name):
            return j
    return None


def read_csv(
    fh: IO[bytes], *, sample_rate_hz: float | None = None, time_column: str | None = None
) -> tuple[list[ParsedChannel], dict[str, Any]]:
    """Parse a CSV/TSV file into SI channels sharing one time base.

    Parameters
    ----------
    fh : binary file object (seekable).
    sample_rate_hz : rate [Hz] to use when the file has no time column.
    time_column : name of the time column (default: recognised by name, e.g. ``t``, ``time``, ``time_ms``).
    """
    encoding = _sniff_encoding(fh)
    total_bytes = source_size(fh)
    text = io.TextIOWrapper(fh, encoding=encoding, newline=None)
    try:
        return _read_text(text, total_bytes, sample_rate_hz, time_column, encoding)
    except UnicodeDecodeError as exc:
        raise BadInput("CSV is not valid UTF-8 text (bytes that cannot be decoded)") from exc
    finally:
        text.detach()


def _read_text(
    text: io.TextIOWrapper,
    total_bytes: int,
    sample_rate_hz: float | None,
    time_column: str | None,
    encoding: str,
) -> tuple[list[ParsedChannel], dict[str, Any]]:
    head, forced = _read_head_lines(text)
    layout = _sniff_layout(head, forced)
    text.seek(0)
    # Skip to the first data line.
    for lineno in range(1, layout.first_data_line):
        line = text.readline(MAX_LINE_CHARS + 1)
        if len(line) > MAX_LINE_CHARS:
            raise BadInput(f"line {lineno} is longer than {MAX_LINE_CHARS} characters")
    sample_bytes = sum(len(line) + 1 for _, line in head[1:]) or 1
    est_rows = int(total_bytes / (sample_bytes / max(len(head) - 1, 1)) * 1.05) + 16
    # The decoded size (rows x columns float64) is bounded as the rows arrive, never after.
    cap_bytes = get_settings().max_decoded_bytes
    max_rows = max(cap_bytes // (8 * len(layout.names)), 2)
    columns = _Columns(len(layout.names), min(est_rows, max_rows))
    line_no = layout.first_data_line
    carry = ""
    while True:
        block = text.read(CHUNK_CHARS)
        if not block:
            chunk, carry = carry, ""
        else:
            data = carry + block
            cut = data.rfind("\n")
            if cut < 0:
                if len(data) > MAX_LINE_CHARS:
                    raise BadInput(f"line {line_no} is longer than {MAX_LINE_CHARS} characters")
                carry = data
                continue
            chunk, carry = data[: cut + 1], data[cut + 1 :]
            if len(carry) > MAX_LINE_CHARS:
                raise BadInput(
                    f"line {line_no + chunk.count(chr(10))} is longer than {MAX_LINE_CHARS} characters"
                )
        if chunk.strip():
            parsed = _parse_chunk(chunk, line_no, layout)
            if columns.n + parsed.shape[0] > max_rows:
                raise TooLarge(
                    decoded_too_large(
                        f"the CSV, {columns.n + parsed.shape[0]:,} rows x {len(layout.names)} numeric"
                        f" column(s) by line {line_no + chunk.count(chr(10))},",
                        (columns.n + parsed.shape[0]) * len(layout.names) * 8,
                        cap_bytes,
                    )
                )
            columns.append(parsed)
        line_no += chunk.count("\n")
        if not block:
            break
    cols = columns.finish()
    n = cols[0].size if cols else 0
    if n < 2:
        raise BadInput(f"CSV has {n} data row(s); need at least two")
    meta: dict[str, Any] = {
        "delimiter": layout.delimiter if layout.delimiter is not None else "whitespace",
        "encoding": encoding,
        "header": layout.header_line is not None,
        "decimal_comma": layout.decimal_comma,
        "rows": n,
    }
    if layout.skipped:
        meta["skipped_columns"] = list(layout.skipped)
    t_idx = _time_column_index(layout, time_column)
    time_s = None
    tq = None
    if t_idx is not None:
        time_s, tmeta = time_to_seconds(cols[t_idx], layout.names[t_idx], layout.units[t_idx])
        meta.update(tmeta, time_column=layout.names[t_idx])
        check_time(time_s, row_offset=1, row_label="data row")
        tq = analyse_time(time_s)
        if sample_rate_hz is not None and abs(tq.sample_rate_hz - sample_rate_hz) > 0.01 * sample_rate_hz:
            raise BadInput(
                f"sample rate {sample_rate_hz} Hz was given but the time column '{layout.names[t_idx]}' says {tq.sample_rate_hz:.6g} Hz"
            )
    elif sample_rate_hz is None:
        raise BadInput(f"no time column found (columns: {layout.names}); give the sample rate")
    channels = [
        make_channel(
            name,
            layout.units[j],
            cols[j],
            sample_rate_hz=None if time_s is not None else sample_rate_hz,
            time_s=time_s,
            time_quality=tq,
            row_offset=1,
            row_label="data row",
        )
        for j, name in enumerate(layout.names)
        if j != t_idx
    ]
    if not channels:
        raise BadInput("CSV has a time column but no data columns")
    return channels, meta
