"""Export stored channels as CSV (streamed) or RPC III (written by rpc3-file, float32 or int16)."""

from __future__ import annotations

import io
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from server.errors import BadInput
from server.recordings.parsed import ParsedChannel

CSV_ROWS_PER_CHUNK = 65536
_RPC_FIELD_BYTES = 95  # a header value is 96 bytes, NUL padded


def common_time_base(channels: list[ParsedChannel]) -> np.ndarray:
    """The one time axis [s] all channels share, or BadInput saying why there is none."""
    if not channels:
        raise BadInput("no channels to export")
    first = channels[0]
    for ch in channels[1:]:
        if ch.n_samples != first.n_samples:
            raise BadInput(
                f"channels '{first.name}' and '{ch.name}' differ in length; export them separately (channels=...)"
            )
    if all(ch.time_s is None for ch in channels):
        if any(
            abs(ch.sample_rate_hz - first.sample_rate_hz) > 1e-9 * first.sample_rate_hz for ch in channels
        ):
            raise BadInput("channels differ in sample rate; export them separately (channels=...)")
        return first.start_s + np.arange(first.n_samples) / first.sample_rate_hz
    t0 = first.time_s
    if t0 is None or any(ch.time_s is None or not np.array_equal(ch.time_s, t0) for ch in channels[1:]):
        raise BadInput("channels have different time bases; export them separately (channels=...)")
    return t0


def _csv_header_field(text: str) -> str:
    if any(c in text for c in ',"\n\r'):
        return '"' + text.replace('"', '""').replace("\n", " ").replace("\r", " ") + '"'
    return text


def csv_chunks(channels: list[ParsedChannel]) -> Iterator[bytes]:
    """CSV bytes: header ``t [s],<name> [<unit>],...`` then rows (9 significant digits)."""
    t = common_time_base(channels)
    header = ["t [s]"] + [_csv_header_field(f"{c.name} [{c.unit}]" if c.unit else c.name) for c in channels]
    yield (",".join(header) + "\n").encode()
    data = [c.samples for c in channels]
    for start in range(0, t.size, CSV_ROWS_PER_CHUNK):
        stop = start + CSV_ROWS_PER_CHUNK
        block = np.column_stack([t[start:stop]] + [d[start:stop] for d in data])
        buf = io.StringIO()
        np.savetxt(buf, block, delimiter=",", fmt="%.9g")
        yield buf.getvalue().encode()


def _latin1(text: str) -> str:
    return text.encode("latin-1", "replace")[:_RPC_FIELD_BYTES].decode("latin-1")


def write_rpc3(channels: list[ParsedChannel], *, data_type: str = "float") -> Path:
    """Write an RPC III file to a temporary path (the caller deletes it). Channels must be uniform, one rate.

    ``data_type`` ``float`` stores float32 (lossless for the stored samples); ``int16``
    quantises to 16 bits with a per-channel SCALE (max |x| / 32752).
    """
    import rpc3
    import rpc3.rpc3 as rpc3_impl

    common_time_base(channels)
    if any(ch.time_s is not None for ch in channels):
        raise BadInput("RPC III needs uniformly sampled channels; upload with resample=true to get them")
    for ch in channels:  # RPC III readers (ours included) refuse NaN/inf; CSV carries them as written
        bad = np.flatnonzero(~np.isfinite(ch.samples))
        if bad.size:
            raise BadInput(
                f"RPC III cannot carry non-finite samples: channel '{ch.name}' is {ch.samples[bad[0]]} "
                f"at sample {bad[0]} ({bad.size} such samples); download CSV instead"
            )
    if data_type not in ("float", "int16"):
        raise BadInput("rpc3 data_type must be 'float' or 'int16'")
    rpc3_impl.progressbar = False  # rpc3-file prints a tqdm bar to stderr otherwise
    dt = 1.0 / channels[0].sample_rate_hz
    out = [
        rpc3.Channel(
            name=_latin1(c.name), unit=_latin1(c.unit), dt=dt, data=np.asarray(c.samples, np.float32)
        )
        for c in channels
    ]
    fd, name = tempfile.mkstemp(suffix=".rsp", prefix="roadlab-export-")
    os.close(fd)
    try:
        rpc3.write(name, out, datatype=float if data_type == "float" else int, overwrite=True)
    except Exception:
        Path(name).unlink(missing_ok=True)
        raise
    return Path(name)
