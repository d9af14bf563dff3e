"""Accumulate range-mean matrices counted on different grids (a campaign's runs) onto one grid.

Each run's stored range-mean matrix has its own bin edges (the class grid follows that run's
span), so the matrices cannot be added cell by cell. The sum re-bins every cell's cycles, by
the cell's centre, into a common grid that covers all of them: ranges 0 .. the largest upper
range edge, means from the lowest to the highest mean edge. The total number of cycles is
kept exactly; a cycle moves by at most half a source cell plus one common cell, which is the
resolution the plot shows anyway. Exact counting would need every run's cycles again.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from roadlab_core.errors import InvalidInput
from roadlab_core.fatigue.rainflow import Matrix


def _as_matrix(m: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    try:
        r = np.asarray(m["row_edges"], dtype=np.float64)
        c = np.asarray(m["col_edges"], dtype=np.float64)
        n = np.asarray(m["counts"], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise InvalidInput(f"not a range-mean matrix ({exc})") from None
    if n.shape != (r.size - 1, c.size - 1) or not (np.all(np.isfinite(n)) and np.all(np.isfinite(r))):
        raise InvalidInput(f"range-mean matrix of shape {n.shape} does not match its edges")
    return r, c, n


def sum_range_mean(matrices: Sequence[Mapping[str, Any]], bins: int = 16) -> Matrix | None:
    """Sum of `matrices` (`Matrix.to_dict()` of range-mean matrices) on a common bins x bins grid, or None."""
    if not 1 <= bins <= 512:
        raise InvalidInput(f"matrix bins must be 1..512, got {bins}")
    parts = [_as_matrix(m) for m in matrices]
    if not parts:
        return None
    r_hi = max(float(r[-1]) for r, _, _ in parts)
    c_lo = min(float(c[0]) for _, c, _ in parts)
    c_hi = max(float(c[-1]) for _, c, _ in parts)
    if r_hi <= 0:
        r_hi = 1.0  # only flat records: one grid of unit width keeps the zero-range cycles
    if c_hi <= c_lo:
        c_lo, c_hi = c_lo - 0.5, c_lo + 0.5
    r_edges = np.linspace(0.0, r_hi, bins + 1)
    c_edges = np.linspace(c_lo, c_hi, bins + 1)
    total = np.zeros((bins, bins))
    for r, c, n in parts:
        rc, cc = np.meshgrid(0.5 * (r[:-1] + r[1:]), 0.5 * (c[:-1] + c[1:]), indexing="ij")
        h, _, _ = np.histogram2d(rc.ravel(), cc.ravel(), bins=(r_edges, c_edges), weights=n.ravel())
        total += h
    return Matrix(r_edges, c_edges, total, "range", "mean")
