"""A run recording as named, uniformly sampled channels, exported with the recordings' CSV and
RPC III writers (`server.recordings.export`), so every download in RoadLab has one format."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from roadlab_core.loop_rate import LOOP_RATE_HZ
from roadlab_core.wire.run_recording import ACTUATORS, RunRecording
from server.errors import BadInput
from server.recordings.export import csv_chunks, write_rpc3
from server.recordings.parsed import ParsedChannel

# recording field -> (channel stem, unit); channel name = f"{stem}_{actuator}"
_FIELDS = (
    ("ref_x_m", "ref_x", "m"),
    ("ref_v_m_s", "ref_v", "m/s"),
    ("ref_a_m_s2", "ref_a", "m/s^2"),
    ("x_m", "x", "m"),
    ("p_a_pa", "p_a", "Pa"),
    ("p_b_pa", "p_b", "Pa"),
    ("u_v", "u", "V"),
)


def _channel(name: str, unit: str, samples: np.ndarray, rate_hz: float, start_s: float) -> ParsedChannel:
    return ParsedChannel(
        name=name,
        unit=unit,
        original_unit=unit,
        unit_known=True,
        sample_rate_hz=rate_hz,
        samples=np.asarray(samples, dtype=np.float64),
        start_s=start_s,
    )


def recording_channels(rec: RunRecording) -> list[ParsedChannel]:
    """Every recorded series per actuator, the error e = x_ref - x, the estimates theta and the response
    channels (under their own names and units).

    The loop ticks are uniform, so channels carry a rate (1 / median tick) and a start time.
    """
    rate = float(1.0 / np.median(np.diff(rec.t_s))) if rec.n > 1 else LOOP_RATE_HZ
    start = float(rec.t_s[0]) if rec.n else 0.0
    out: list[ParsedChannel] = []
    for field, stem, unit in _FIELDS:
        data = getattr(rec, field)
        out.extend(
            _channel(f"{stem}_{act}", unit, data[:, i], rate, start) for i, act in enumerate(ACTUATORS)
        )
    err = rec.error_m
    out.extend(_channel(f"e_{act}", "m", err[:, i], rate, start) for i, act in enumerate(ACTUATORS))
    for p, name in enumerate(rec.theta_names):
        out.extend(
            _channel(f"theta_{name}_{act}", "1", rec.theta[:, i, p], rate, start)
            for i, act in enumerate(ACTUATORS)
        )
    for c, (name, unit) in enumerate(zip(rec.response_names, rec.response_units, strict=True)):
        out.append(_channel(name, unit, rec.response[:, c], rate, start))
    return out


def recording_csv(rec: RunRecording) -> Iterator[bytes]:
    """CSV chunks: header `t [s],ref_x_front [m],...` then one row per loop tick."""
    return csv_chunks(recording_channels(rec))


def recording_rpc3(rec: RunRecording) -> Path:
    """An RPC III file (float32) in a temporary path the caller deletes."""
    if rec.n < 2:
        raise BadInput("the run recorded fewer than two samples; there is nothing to export as RPC III")
    return write_rpc3(recording_channels(rec))
