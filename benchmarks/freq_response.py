"""Closed-loop frequency response x / x_ref of a controller on a rig, from a small-signal multisine.

Used by benchmarks/robustness.py (the documented table and plot, 8 s window) and by
benchmarks/tune_controllers.py (the tuner's response requirement, a shorter window with other
phases). The reference is a multisine on exact FFT bins of the analysis window (whole periods), at
most 0.2 mm and 10 mm/s per line (small signal), faded in by the rig's reference shaping; the
response is the ratio of the measured to the reference spectrum at those bins, per actuator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from rig_worker.controllers.spec import ControllerSpec
from rig_worker.plant.params import PlantParams
from rig_worker.sim.session import simulate
from roadlab_core.loop_rate import LOOP_RATE_HZ
from roadlab_core.signal.envelope import RigEnvelope
from roadlab_core.signal.reference import ShapingOptions, channel_pair, shape_reference
from roadlab_core.signal.sampled_displacement import SampledDisplacement

LINE_AMPLITUDE_M = 2e-4  # per line, at most
LINE_VELOCITY_M_S = 0.01  # per line, at most (above ~8 Hz the amplitude falls as 1/f)


@dataclass(frozen=True)
class Sweep:
    f_lo_hz: float = 0.5
    f_hi_hz: float = 40.0
    n_lines: int = 28  # log-spaced, rounded to the window's bins (duplicates dropped)
    window_s: float = 8.0  # analysis window: whole periods of every line, resolution 1 / window_s
    start_s: float = 1.5  # the window starts this long after the fade-in (0.5 s) ends
    seed: int = 5  # random line phases

    def lines_hz(self) -> np.ndarray:
        df = 1.0 / self.window_s
        return np.unique(np.round(np.geomspace(self.f_lo_hz, self.f_hi_hz, self.n_lines) / df)) * df


def multisine(sweep: Sweep) -> Any:
    """Reference samples of the sweep's multisine on both actuators (rear = front)."""
    freqs = sweep.lines_hz()
    fs = 4 * LOOP_RATE_HZ
    t = np.arange(0.0, sweep.start_s + sweep.window_s + 1.0, 1.0 / fs)
    phases = np.random.default_rng(sweep.seed).uniform(0, 2 * np.pi, freqs.size)
    amps = np.minimum(LINE_AMPLITUDE_M, LINE_VELOCITY_M_S / (2 * np.pi * freqs))
    x = np.sum(amps[:, None] * np.sin(2 * np.pi * freqs[:, None] * t[None, :] + phases[:, None]), axis=0)
    src = SampledDisplacement(t, x, 1.5 * sweep.f_hi_hz)
    shaped = shape_reference(*channel_pair(src, src), RigEnvelope(), ShapingOptions(fade_s=0.5))
    return shaped.sample(LOOP_RATE_HZ)


def response(rec: Any, sweep: Sweep) -> np.ndarray:
    """(2, n_lines) complex x / x_ref per actuator at the sweep's lines, from a completed run's recording."""
    df = 1.0 / sweep.window_s
    k0 = int(round((sweep.start_s + 0.5) * LOOP_RATE_HZ))
    n = int(round(sweep.window_s * LOOP_RATE_HZ))
    bins = np.round(sweep.lines_hz() / df).astype(int)
    h = []
    for i in range(2):
        xr = rec.ref_x_m[k0 : k0 + n, i]
        xm = rec.x_m[k0 : k0 + n, i]
        h.append(np.fft.rfft(xm - np.mean(xm))[bins] / np.fft.rfft(xr - np.mean(xr))[bins])
    return np.array(h)


def measure(
    spec: ControllerSpec, rig: PlantParams, sweep: Sweep, ref: Any = None, seed: int = 11
) -> tuple[str, np.ndarray | None]:
    """(status, x / x_ref) of one closed-loop run of the sweep's multisine (`ref`: its samples, if built
    already); the response is None when the run did not complete."""
    res = simulate(multisine(sweep) if ref is None else ref, rig, spec, seed=seed)
    if res.status != "completed":
        return res.status, None
    return res.status, response(res.recording, sweep)


def peak_ratio(h: np.ndarray) -> float:
    """The largest amplitude ratio |x / x_ref| over both actuators and every line."""
    return float(np.max(np.abs(h))) if h.size else math.nan
