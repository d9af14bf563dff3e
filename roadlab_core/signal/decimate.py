"""Peak-preserving decimation for plots: equal-count buckets, each keeping its minimum and maximum.

`min_max_envelope` (server: recording windows, fit overlays) gives per bucket the mean, min and
max; `min_max_indices` (live plots) picks the samples where each bucket's min and max lie.
"""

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


def min_max_indices(x: np.ndarray, max_points: int) -> np.ndarray:
    """Indices (ascending) of the minimum and maximum of each of ``max_points // 2`` equal buckets of x.

    Parameters
    ----------
    x : (N,) float, any unit.
    max_points : at most this many indices (>= 2); with N <= max_points every index comes back.
    """
    n = x.shape[0]
    if n <= max_points:
        return np.arange(n)
    if max_points < 2:
        raise ValueError("max_points must be >= 2")
    edges = np.unique(np.linspace(0, n, max_points // 2 + 1).astype(np.int64))
    starts = edges[:-1]
    sizes = np.diff(edges)
    # pad every bucket to the longest one with NaN, then argmin/argmax along rows
    width = int(sizes.max())
    grid = np.full((starts.size, width), np.nan)
    offsets = np.arange(width)
    valid = offsets[None, :] < sizes[:, None]
    grid[valid] = x[(starts[:, None] + offsets[None, :])[valid]]
    lo = starts + np.nanargmin(grid, axis=1)
    hi = starts + np.nanargmax(grid, axis=1)
    return np.sort(np.stack([lo, hi], axis=1), axis=1).ravel()
