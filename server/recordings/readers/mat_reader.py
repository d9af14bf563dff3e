"""MATLAB .mat reader (v4/v5/v7 via scipy.io.loadmat): numeric vectors and matrix columns become channels.

Conventions: a vector named like a time column (``t``, ``time``, ``time_s``...) is the time
base [s] (``time_ms`` in ms); otherwise a scalar ``fs``/``sample_rate_hz`` [Hz] or ``dt`` [s]
gives the rate. Units come from an optional struct ``units`` (``units.az = 'g'``) or from a
name suffix (``az_g``). Structs are flattened with dots (``front.az``). All channels must
have the same length. v7.3 files are HDF5 and get a 4xx asking for ``save -v7``.
"""

from __future__ import annotations

from typing import IO, Any

import numpy as np

from server.errors import BadInput
from server.recordings.readers.common import check_time, make_channel
from server.recordings.readers.timebase import is_time_name, time_to_seconds
from server.recordings.readers.types import ParsedChannel
from server.recordings.units import split_header

RATE_NAMES = {"fs", "sample_rate", "sample_rate_hz", "samplerate", "sampling_rate", "sr", "rate_hz"}
STEP_NAMES = {"dt", "delta_t", "ts", "sample_time"}
_MAX_DEPTH = 3
# Compressed v7 variables can expand enormously (a "zip bomb"): top-level variables are sized
# from the file's own headers before anything is decompressed. [bytes]
MAX_DECODED_BYTES = 4 * 2**30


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
        declared = sum(int(np.prod(shape, dtype=np.float64)) for _, shape, _ in scipy.io.whosmat(fh))
        fh.seek(0)
        if declared * 8 > MAX_DECODED_BYTES:
            raise BadInput(
                f"MATLAB file declares {declared} values ({declared * 8 / 2**30:.1f} GiB as float64); "
                f"at most {MAX_DECODED_BYTES / 2**30:.0f} GiB are accepted"
            )
        return scipy.io.loadmat(fh, simplify_cells=True)
    except BadInput:
        raise
    except NotImplementedError as exc:
        raise BadInput(f"MATLAB file not supported: {exc}; save with -v7") from None
    except Exception as exc:  # scipy raises ValueError, TypeError, OSError... on corrupt files
        raise BadInput(f"not a readable MATLAB file: {exc.__class__.__name__}: {exc}") from None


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
