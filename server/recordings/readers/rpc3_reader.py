"""MTS RPC III time-history reader (.rsp/.tim/.drv): header parsing, int16 x SCALE or float32 data, padding.

Why not ``rpc3-file`` for reading: it only opens paths, returns float32 and decides the
padding by a heuristic over a whole group; we need file objects (uploads), float64 and a
padding rule tied to the header (see :func:`_measured_points`). rpc3-file is still used as
an independent oracle in the tests and as the writer for export.

Layout: the header is NUM_HEADER_BLOCKS x 512 bytes of 128-byte records (32-byte key,
96-byte value, NUL/space padded). Data follow in groups of PTS_PER_GROUP points per
channel, channel after channel; a group holds PTS_PER_GROUP / PTS_PER_FRAME frames, the
file declares FRAMES frames, and the last group is filled up to a whole group.
"""

from __future__ import annotations

from typing import IO, Any

import numpy as np

from roadlab_core.json_safe import json_safe
from server.errors import BadInput
from server.recordings.parsed import ParsedChannel
from server.recordings.readers.common import make_channel, source_size, unique_names

_RECORD = 128
_BLOCK = 512
_MAX_HEADER_BLOCKS = 1024
_STAT_KEYS = ("max", "min", "mean", "std", "rms")  # order of NCODE_STAT1_CHAN_n; std uses N-1


def _decode(raw: bytes) -> str:
    return raw.split(b"\x00", 1)[0].decode("latin-1").strip()


def read_header(fh: IO[bytes]) -> dict[str, str]:
    """Header parameters as strings, validated: FORMAT, NUM_HEADER_BLOCKS, NUM_PARAMS first."""
    fh.seek(0)
    first = fh.read(3 * _RECORD)
    if len(first) < 3 * _RECORD:
        raise BadInput("RPC III file too short for a header")
    keys = [_decode(first[i * _RECORD : i * _RECORD + 32]) for i in range(3)]
    if keys != ["FORMAT", "NUM_HEADER_BLOCKS", "NUM_PARAMS"]:
        raise BadInput("not an RPC III file: header must start with FORMAT, NUM_HEADER_BLOCKS, NUM_PARAMS")
    try:
        blocks = int(_decode(first[_RECORD + 32 : 2 * _RECORD]))
        n_params = int(_decode(first[2 * _RECORD + 32 : 3 * _RECORD]))
    except ValueError as exc:
        raise BadInput("RPC III header: NUM_HEADER_BLOCKS and NUM_PARAMS must be integers") from exc
    if not 0 < blocks <= _MAX_HEADER_BLOCKS:
        raise BadInput(f"RPC III header: NUM_HEADER_BLOCKS={blocks} out of range 1..{_MAX_HEADER_BLOCKS}")
    if not 3 <= n_params <= blocks * _BLOCK // _RECORD:
        raise BadInput(f"RPC III header: NUM_PARAMS={n_params} does not fit in {blocks} header blocks")
    fh.seek(0)
    raw = fh.read(n_params * _RECORD)
    if len(raw) < n_params * _RECORD:
        raise BadInput("RPC III file truncated inside its header")
    params: dict[str, str] = {}
    for i in range(n_params):
        rec = raw[i * _RECORD : (i + 1) * _RECORD]
        key = _decode(rec[:32])
        if key:
            params[key] = _decode(rec[32:])
    params["NUM_HEADER_BLOCKS"] = str(blocks)
    return params


def _int(params: dict[str, str], key: str, *, default: int | None = None, minimum: int = 1) -> int:
    if key not in params:
        if default is None:
            raise BadInput(f"RPC III header lacks {key}")
        return default
    try:
        value = int(float(params[key]))
    except ValueError as exc:
        raise BadInput(f"RPC III header: {key}={params[key]!r} is not a number") from exc
    if value < minimum:
        raise BadInput(f"RPC III header: {key}={value} must be >= {minimum}")
    return value


def _float(params: dict[str, str], key: str) -> float:
    try:
        value = float(params[key])
    except KeyError as exc:
        raise BadInput(f"RPC III header lacks {key}") from exc
    except ValueError as exc:
        raise BadInput(f"RPC III header: {key}={params[key]!r} is not a number") from exc
    if not np.isfinite(value):
        raise BadInput(f"RPC III header: {key} is not finite")
    return value


def _header_stats(params: dict[str, str], i: int) -> dict[str, float] | None:
    text = params.get(f"NCODE_STAT1_CHAN_{i}")
    if not text:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        return None
    if len(values) < len(_STAT_KEYS):
        return None
    return dict(zip(_STAT_KEYS, values, strict=False))


def _measured_points(data: np.ndarray, declared: int, pts_per_frame: int, samples_param: int | None) -> int:
    """How many of the declared points are measured.

    With a SAMPLES parameter the header says it exactly. Without one the file only declares
    whole frames (FRAMES x PTS_PER_FRAME), and writers fill the last frame by repeating each
    channel's final value. We strip that hold: the trailing run, shorter than one frame, over
    which *every* channel repeats its final raw value (the first of those values is kept, it
    was measured). Independent noisy channels never hold simultaneously by chance.
    """
    if samples_param is not None:
        return samples_param
    tail = data[:, :declared]
    last = tail[:, -1:]
    limit = min(pts_per_frame - 1, declared - 1)
    window = tail[:, declared - 1 - limit : declared - 1]  # the `limit` points before the last
    same = np.all(window == last, axis=0)[::-1]  # walking backwards from the end
    run = int(np.argmin(same)) if not same.all() else int(same.size)
    return declared - run


def read_rpc3(fh: IO[bytes]) -> tuple[list[ParsedChannel], dict[str, Any]]:
    """Parse an RPC III time history into SI channels and the header as metadata.

    Metadata adds ``header_points`` (FRAMES x PTS_PER_FRAME), ``measured_points`` and
    ``padding_stripped_points``.
    """
    params = read_header(fh)
    fmt = params["FORMAT"].upper()
    if fmt in ("BINARY", "BINARY_IEEE_LITTLE_END"):
        order = "<"
    elif fmt == "BINARY_IEEE_BIG_END":
        order = ">"
    else:
        raise BadInput(f"RPC III FORMAT={params['FORMAT']!r} not supported (binary files only)")
    file_type = params.get("FILE_TYPE", "TIME_HISTORY").upper()
    if file_type != "TIME_HISTORY":
        raise BadInput(f"RPC III FILE_TYPE={file_type!r} is not a time history")
    data_type = params.get("DATA_TYPE", "SHORT_INTEGER").upper()
    if data_type == "SHORT_INTEGER":
        dtype = np.dtype(order + "i2")
    elif data_type == "FLOATING_POINT":
        dtype = np.dtype(order + "f4")
    else:
        raise BadInput(f"RPC III DATA_TYPE={data_type!r} not supported")
    n_channels = _int(params, "CHANNELS")
    if n_channels > 4096:
        raise BadInput(f"RPC III header: CHANNELS={n_channels} is implausible")
    delta_t = _float(params, "DELTA_T")
    if delta_t <= 0:
        raise BadInput("RPC III header: DELTA_T must be > 0")
    ppf = _int(params, "PTS_PER_FRAME")
    ppg = _int(params, "PTS_PER_GROUP", default=ppf)
    if ppg % ppf:
        raise BadInput(f"RPC III header: PTS_PER_GROUP={ppg} is not a multiple of PTS_PER_FRAME={ppf}")
    frames = _int(params, "FRAMES")
    frames_per_group = ppg // ppf
    groups = -(-frames // frames_per_group)
    declared = frames * ppf
    samples_param = _int(params, "SAMPLES", minimum=0) if "SAMPLES" in params else None
    if samples_param is not None and samples_param > declared:
        raise BadInput(f"RPC III header: SAMPLES={samples_param} exceeds FRAMES x PTS_PER_FRAME={declared}")
    header_bytes = int(params["NUM_HEADER_BLOCKS"]) * _BLOCK
    data_bytes = groups * ppg * n_channels * dtype.itemsize
    size = source_size(fh)
    if size < header_bytes + data_bytes:
        raise BadInput(
            f"RPC III file truncated: header declares {frames} frames ({header_bytes + data_bytes} bytes), file has {size}"
        )
    fh.seek(header_bytes)
    raw = np.frombuffer(fh.read(data_bytes), dtype=dtype)
    data = raw.reshape(groups, n_channels, ppg).transpose(1, 0, 2).reshape(n_channels, groups * ppg)
    n = _measured_points(data, declared, ppf, samples_param)
    if n < 2:
        raise BadInput("RPC III file holds fewer than two points")
    names = unique_names([params.get(f"DESC.CHAN_{i}", f"channel_{i}") for i in range(1, n_channels + 1)])
    channels = []
    for i in range(1, n_channels + 1):
        scale = _float(params, f"SCALE.CHAN_{i}") if data_type == "SHORT_INTEGER" else 1.0
        values = data[i - 1, :n].astype(np.float64) * scale
        channels.append(
            make_channel(
                names[i - 1],
                params.get(f"UNITS.CHAN_{i}"),
                values,
                sample_rate_hz=1.0 / delta_t,
                header_stats=_header_stats(params, i),
            )
        )
    meta: dict[str, Any] = {k: json_safe(v) for k, v in params.items()}
    meta.update(header_points=declared, measured_points=n, padding_stripped_points=declared - n)
    return channels, meta
