"""MATLAB .mat reader (v4/v5/v7 via scipy.io.loadmat): numeric vectors and matrix columns become channels.

Conventions: a vector named like a time column (``t``, ``time``, ``time_s``...) is the time
base [s] (``time_ms`` in ms); otherwise a scalar ``fs``/``sample_rate_hz`` [Hz] or ``dt`` [s]
gives the rate. Units come from an optional struct ``units`` (``units.az = 'g'``) or from a
name suffix (``az_g``). Structs are flattened with dots (``front.az``). All channels must
have the same length. v7.3 files are HDF5 and get a 4xx asking for ``save -v7``.
"""

from __future__ import annotations

import io
import struct
import zlib
from typing import IO, Any

import numpy as np

from server.config import get_settings
from server.errors import BadInput, TooLarge, check_decoded, decoded_too_large
from server.recordings.parsed import ParsedChannel
from server.recordings.readers.common import check_time, make_channel
from server.recordings.readers.timebase import is_time_name, time_to_seconds
from server.recordings.units import split_header

RATE_NAMES = {"fs", "sample_rate", "sample_rate_hz", "samplerate", "sampling_rate", "sr", "rate_hz"}
STEP_NAMES = {"dt", "delta_t", "ts", "sample_time"}
_MAX_DEPTH = 3
# Compressed v7 variables can expand enormously (a "zip bomb") and a struct or cell can declare
# gigabytes inside one top-level variable: before scipy decodes anything, `_declared_values` walks
# every variable's headers (inflating a compressed one with a running count, never past the cap)
# and counts the values of every array at any depth against ROADLAB_MAX_DECODED_BYTES.
MAX_ARRAYS = 100_000  # arrays (struct fields, cell elements) in one file; each costs a Python object
MAX_NESTING = 32


def _flatten(prefix: str, value: Any, out: dict[str, Any], depth: int) -> None:
    if isinstance(value, dict):
        if depth >= _MAX_DEPTH:
            return
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out, depth + 1)
    else:
        out[prefix] = value


def _load(fh: IO[bytes]) -> dict[str, Any]:
    import scipy.io

    head = fh.read(128)
    fh.seek(0)
    if b"MATLAB 7.3" in head or head[:8] == b"\x89HDF\r\n\x1a\n":
        raise BadInput(
            "MATLAB v7.3 (HDF5) files are not supported; save with -v7 (save(file, vars{:}, '-v7'))"
        )
    try:
        cap = get_settings().max_decoded_bytes
        if len(head) >= 128 and head[126:128] in (b"IM", b"MI"):  # v5/v7: may compress and nest
            declared = _declared_values(fh, "<" if head[126:128] == b"IM" else ">", cap)
        else:  # v4: flat numeric matrices, uncompressed
            declared = sum(int(np.prod(shape, dtype=object)) for _, shape, _ in scipy.io.whosmat(fh))
        fh.seek(0)
        check_decoded(declared, f"the MATLAB file ({declared:,} values declared)", cap)
        return scipy.io.loadmat(fh, simplify_cells=True)
    except BadInput:
        raise
    except MemoryError:
        raise TooLarge("the MATLAB file does not fit in the server's memory") from None
    except NotImplementedError as exc:
        raise BadInput(f"MATLAB file not supported: {exc}; save with -v7") from None
    except Exception as exc:  # scipy raises ValueError, TypeError, OSError... on corrupt files
        raise BadInput(f"not a readable MATLAB file: {exc.__class__.__name__}: {exc}") from None


_MI_MATRIX, _MI_COMPRESSED = 14, 15
_MX_CELL, _MX_STRUCT, _MX_OBJECT, _MX_SPARSE, _MX_FUNCTION, _MX_OPAQUE = 1, 2, 3, 5, 16, 17
_INFLATE_STEP = 1 << 22


class _Malformed(Exception):
    pass


def _declared_values(fh: IO[bytes], order: str, cap_bytes: int) -> int:
    """Values a MAT v5 file declares, every array at every depth (structs, cells, objects) counted
    by its dimensions. A compressed variable is inflated in steps and refused (413) as soon as it
    passes `cap_bytes`; nothing else is read beyond the array headers."""
    walk = _Walk(order, cap_bytes)
    fh.seek(128)
    while True:
        tag = fh.read(8)
        if len(tag) < 8:
            break
        mdtype, nbytes = struct.unpack(order + "II", tag)
        end = fh.tell() + nbytes
        try:
            if mdtype == _MI_COMPRESSED:
                walk.element(io.BytesIO(_inflate(fh, nbytes, cap_bytes)), 0)
            elif mdtype == _MI_MATRIX:
                fh.seek(-8, 1)
                walk.element(fh, 0)
        except (_Malformed, struct.error) as exc:
            raise BadInput(
                f"not a readable MATLAB file: broken variable header ({exc or 'truncated'})"
            ) from None
        fh.seek(end)
    return walk.values


def _inflate(fh: IO[bytes], nbytes: int, cap_bytes: int) -> bytes:
    inflater = zlib.decompressobj()
    parts: list[bytes] = []
    total = 0
    remaining = nbytes
    try:
        while remaining > 0 and not inflater.eof:
            data = fh.read(min(remaining, 1 << 20))
            if not data:
                break
            remaining -= len(data)
            while data and not inflater.eof:
                out = inflater.decompress(data, _INFLATE_STEP)
                total += len(out)
                if total > cap_bytes:
                    raise TooLarge(
                        f"a compressed MATLAB variable inflates to more than {cap_bytes / 2**20:,.0f} MiB,"
                        " the decoded-size limit (ROADLAB_MAX_DECODED_BYTES)"
                    )
                parts.append(out)
                data = inflater.unconsumed_tail
    except zlib.error as exc:
        raise BadInput(f"not a readable MATLAB file: a compressed variable is corrupt ({exc})") from None
    return b"".join(parts)


class _Walk:
    def __init__(self, order: str, cap_bytes: int) -> None:
        self.order = order
        self.cap_values = cap_bytes // 8
        self.values = 0
        self.arrays = 0

    def _tag(self, f: IO[bytes]) -> tuple[int, int, bytes | None]:
        raw = f.read(8)
        if len(raw) < 8:
            raise _Malformed("truncated")
        mdtype, nbytes = struct.unpack(self.order + "II", raw)
        if mdtype >> 16:  # small data element: 1..4 bytes inside the tag
            small = mdtype >> 16
            if small > 4:
                raise _Malformed("small element longer than 4 bytes")
            return mdtype & 0xFFFF, small, raw[4 : 4 + small]
        return mdtype, nbytes, None

    def _data(self, f: IO[bytes], limit: int = 1 << 20) -> tuple[int, bytes]:
        mdtype, nbytes, small = self._tag(f)
        if small is not None:
            return mdtype, small
        if nbytes > limit:
            raise _Malformed(f"header element of {nbytes} bytes")
        data = f.read(nbytes)
        if len(data) < nbytes:
            raise _Malformed("truncated")
        f.seek((-nbytes) % 8, 1)
        return mdtype, data

    def element(self, f: IO[bytes], depth: int) -> None:
        """One miMATRIX element at f's position; leaves f at its end."""
        mdtype, nbytes, small = self._tag(f)
        if mdtype != _MI_MATRIX or small is not None:
            raise _Malformed(f"element type {mdtype} where an array was expected")
        end = f.tell() + nbytes
        self.arrays += 1
        if self.arrays > MAX_ARRAYS:
            raise TooLarge(f"the MATLAB file holds more than {MAX_ARRAYS:,} arrays (struct fields, cells)")
        if depth > MAX_NESTING:
            raise BadInput(f"the MATLAB file nests structs or cells deeper than {MAX_NESTING} levels")
        if nbytes:
            self._matrix(f, depth)
        f.seek(end)

    def _matrix(self, f: IO[bytes], depth: int) -> None:
        _, flags = self._data(f)
        if len(flags) < 8:
            raise _Malformed("array flags")
        flags0, nzmax = struct.unpack(self.order + "II", flags[:8])
        cls, is_complex = flags0 & 0xFF, bool(flags0 & 0x800)
        if cls in (_MX_FUNCTION, _MX_OPAQUE):
            return  # loadmat refuses or skips these
        _, dims_raw = self._data(f)
        dims = struct.unpack(self.order + f"{len(dims_raw) // 4}i", dims_raw[: len(dims_raw) // 4 * 4])
        if any(d < 0 for d in dims):
            raise _Malformed("negative dimension")
        count = 1
        for d in dims:
            count *= d
        self._data(f)  # array name
        if cls in (_MX_STRUCT, _MX_OBJECT):
            if cls == _MX_OBJECT:
                self._data(f)  # class name
            _, length_raw = self._data(f)
            (name_len,) = struct.unpack(self.order + "i", length_raw[:4].ljust(4, b"\0"))
            _, names = self._data(f)
            fields = len(names) // name_len if name_len > 0 else 0
            self._children(f, count * fields, depth)
        elif cls == _MX_CELL:
            self._children(f, count, depth)
        elif cls == _MX_SPARSE:
            self._add(nzmax * (3 if is_complex else 2) + (dims[1] + 1 if len(dims) > 1 else 1))
        else:  # numeric, logical, char
            self._add(count * (2 if is_complex else 1))

    def _children(self, f: IO[bytes], n: int, depth: int) -> None:
        if n > MAX_ARRAYS:
            raise TooLarge(f"the MATLAB file declares {n:,} struct fields or cells; at most {MAX_ARRAYS:,}")
        for _ in range(n):
            self.element(f, depth + 1)

    def _add(self, values: int) -> None:
        self.values += values
        if self.values > self.cap_values:
            raise TooLarge(
                decoded_too_large(
                    f"the MATLAB file (at least {self.values:,} values declared)",
                    self.values * 8,
                    self.cap_values * 8,
                )
            )


def _scalar(value: Any) -> float | None:
    arr = np.asarray(value)
    if arr.dtype.kind in "biuf" and arr.size == 1:
        return float(arr.reshape(()))
    return None


def read_mat(
    fh: IO[bytes], *, sample_rate_hz: float | None = None, time_column: str | None = None
) -> tuple[list[ParsedChannel], dict[str, Any]]:
    raw = _load(fh)
    flat: dict[str, Any] = {}
    units_struct = raw.get("units")
    for k, v in raw.items():
        if k.startswith("__") or k == "units":
            continue
        _flatten(k, v, flat, 0)
    units: dict[str, str] = {}
    if isinstance(units_struct, dict):
        units = {str(k): str(v) for k, v in units_struct.items() if isinstance(v, str)}
    rate = sample_rate_hz
    time_name: str | None = None
    vectors: dict[str, np.ndarray] = {}
    skipped: list[str] = []
    for name, value in flat.items():
        leaf = name.rsplit(".", 1)[-1].lower()
        scalar = _scalar(value)
        if scalar is not None:
            if leaf in RATE_NAMES and rate is None:
                rate = scalar
            elif leaf in STEP_NAMES and rate is None and scalar > 0:
                rate = 1.0 / scalar
            continue
        arr = np.asarray(value)
        if arr.dtype.kind == "c":
            raise BadInput(f"variable '{name}' is complex; only real channels are accepted")
        if arr.dtype.kind not in "biuf" or arr.size < 2:
            skipped.append(name)
            continue
        arr = np.squeeze(arr)
        if arr.ndim == 1:
            vectors[name] = arr.astype(np.float64)
        elif arr.ndim == 2:
            cols = arr if arr.shape[0] >= arr.shape[1] else arr.T
            for j in range(cols.shape[1]):
                vectors[f"{name}_{j + 1}"] = cols[:, j].astype(np.float64)
        else:
            skipped.append(name)
            continue
        if time_column is not None:
            if name == time_column:
                time_name = name
        elif time_name is None and is_time_name(leaf):
            time_name = name
    if time_column is not None and time_name is None:
        raise BadInput(f"time variable {time_column!r} not found; variables are {sorted(vectors)}")
    if not vectors or (time_name is not None and len(vectors) == 1):
        raise BadInput("MATLAB file has no numeric vectors to use as channels")
    lengths = {n: v.size for n, v in vectors.items()}
    if len(set(lengths.values())) > 1:
        raise BadInput(f"mismatched channel lengths: {lengths}")
    meta: dict[str, Any] = {"variables": sorted(flat), "skipped_variables": skipped}
    time_s = None
    if time_name is not None:
        time_s, tmeta = time_to_seconds(vectors.pop(time_name), time_name, units.get(time_name))
        check_time(time_s)
        meta.update(tmeta, time_variable=time_name)
    elif rate is None:
        raise BadInput(
            "MATLAB file has no time vector and no sample rate (fs / sample_rate_hz / dt); give the sample rate"
        )
    channels = [
        make_channel(
            name,
            units.get(name) or split_header(name).unit,
            values,
            sample_rate_hz=None if time_s is not None else rate,
            time_s=time_s,
        )
        for name, values in vectors.items()
    ]
    return channels, meta
