"""min_max_indices against the obvious per-bucket loop (the live view's former decimation)."""

from __future__ import annotations

import numpy as np
import pytest

from roadlab_core.signal.decimate import min_max_indices


def _loop(x: np.ndarray, max_points: int) -> np.ndarray:
    n = x.shape[0]
    if n <= max_points:
        return np.arange(n)
    edges = np.linspace(0, n, max_points // 2 + 1).astype(int)
    idx: list[int] = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if b <= a:
            continue
        seg = x[a:b]
        idx.extend(sorted((a + int(np.argmin(seg)), a + int(np.argmax(seg)))))
    return np.array(idx)


@pytest.mark.parametrize(("n", "m"), [(5, 10), (10, 10), (11, 10), (1000, 100), (1001, 7), (12345, 400)])
def test_matches_the_loop_and_keeps_the_peaks(n: int, m: int) -> None:
    x = np.random.default_rng(n).standard_normal(n)
    got = min_max_indices(x, m)
    np.testing.assert_array_equal(got, _loop(x, m))
    assert got.size <= max(m, n if n <= m else 0)
    assert int(np.argmax(x)) in got and int(np.argmin(x)) in got
