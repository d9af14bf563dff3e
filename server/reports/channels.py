"""Flatten a run recording into named 1-D channels (with units) for CSV and RPC III downloads."""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from server.signal.run_recording import ACTUATORS, RunRecording

# recording field -> (channel stem, unit suffix, unit); channel name = f"{stem}_{actuator}_{suffix}"
_FIELDS = (
    ("ref_x_m", "ref_x", "m", "m"),
    ("ref_v_m_s", "ref_v", "m_s", "m/s"),
    ("ref_a_m_s2", "ref_a", "m_s2", "m/s^2"),
    ("x_m", "x", "m", "m"),
    ("p_a_pa", "p_a", "pa", "Pa"),
    ("p_b_pa", "p_b", "pa", "Pa"),
    ("u_v", "u", "v", "V"),
)


@dataclass(frozen=True)
class Channel:
    name: str
    unit: str
    values: NDArray[np.float64]  # (N,)


def recording_channels(rec: RunRecording) -> list[Channel]:
    """Every recorded series as its own channel (time excluded), plus the error e = x_ref - x."""
    out: list[Channel] = []
    for field, stem, suffix, unit in _FIELDS:
        data = getattr(rec, field)
        for i, act in enumerate(ACTUATORS):
            out.append(Channel(f"{stem}_{act}_{suffix}", unit, data[:, i]))
    err = rec.error_m
    for i, act in enumerate(ACTUATORS):
        out.append(Channel(f"e_{act}_m", "m", err[:, i]))
    for p, name in enumerate(rec.theta_names):
        for i, act in enumerate(ACTUATORS):
            out.append(Channel(f"theta_{name}_{act}", "1", rec.theta[:, i, p]))
    return out


def recording_csv(rec: RunRecording) -> bytes:
    """CSV: header `t_s,<channel>...` then one row per loop tick (repr-exact floats)."""
    channels = recording_channels(rec)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["t_s", *(c.name for c in channels)])
    if rec.n:
        table = np.column_stack([rec.t_s, *(c.values for c in channels)])
        for row in table:
            writer.writerow([repr(float(v)) for v in row])
    return buf.getvalue().encode()
