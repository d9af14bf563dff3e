"""Pure helpers of the run report: decimation, drift slope (JSON sanitising: tests/roadlab_core)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from server.reports.campaign_report import drift_slope
from server.reports.run_report import decimation_indices


@pytest.mark.parametrize("n", [0, 1, 999, 1000, 1001, 5000, 123457])
def test_decimation_is_strided_bounded_and_keeps_the_ends(n: int) -> None:
    idx = decimation_indices(n, 1000)
    assert len(idx) <= 1000
    if n:
        assert idx[0] == 0 and idx[-1] == n - 1
        steps = np.diff(idx)
        assert (steps > 0).all()
        if steps.size > 1:
            assert (steps[:-1] == steps[0]).all()  # even stride; only the last step may be shorter
    if n <= 1000:
        assert list(idx) == list(range(n))


def test_drift_slope_against_polyfit_and_gaps() -> None:
    y = [0.0, 0.1, None, 0.35, math.nan, 0.5]
    pts = [(0, 0.0), (1, 0.1), (3, 0.35), (5, 0.5)]
    want = np.polyfit([p[0] for p in pts], [p[1] for p in pts], 1)[0] * 100
    got = drift_slope(y)
    assert got["n_runs"] == 4 and got["slope_per_100_runs"] == pytest.approx(want, rel=1e-12)
    assert (got["first"], got["last"]) == (0.0, 0.5)
    assert drift_slope([0.2])["slope_per_100_runs"] is None
    assert drift_slope([])["n_runs"] == 0
