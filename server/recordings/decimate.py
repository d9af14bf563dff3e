"""Peak-preserving decimation for plots: equal-count buckets with min, max and mean per bucket."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Envelope:
    """Decimated signal: per bucket the time of its middle sample, mean, min and max (same length M)."""

    t: np.ndarray
    value: np.ndarray
    min: np.ndarray
    max: np.ndarray
    decimated: bool


def min_max_envelope(t: np.ndarray, x: np.ndarray, max_points: int) -> Envelope:
    """Reduce (N,) samples to at most ``max_points`` buckets without losing peaks.

    Parameters
    ----------
    t : (N,) float, seconds.
    x : (N,) float, any unit.
    max_points : M >= 1; with N <= M the samples come back unchanged (min = max = value).

    The global maximum and minimum of ``x`` always survive in ``max`` and ``min``.
    """
    if max_points < 1:
        raise ValueError("max_points must be >= 1")
    n = x.size
    if n <= max_points:
        return Envelope(t, x, x, x, False)
    starts = np.linspace(0, n, max_points + 1).astype(np.int64)[:-1]
    starts = np.unique(starts)
    counts = np.diff(np.append(starts, n))
    mid = starts + (counts - 1) // 2
    return Envelope(
        t=t[mid],
        value=np.add.reduceat(x, starts) / counts,
        min=np.minimum.reduceat(x, starts),
        max=np.maximum.reduceat(x, starts),
        decimated=True,
    )
