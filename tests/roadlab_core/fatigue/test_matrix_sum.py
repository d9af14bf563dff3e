"""Range-mean matrices of different grids summed on one grid: counts kept, cycles land where they were."""

from __future__ import annotations

import numpy as np
import pytest

from roadlab_core.errors import InvalidInput
from roadlab_core.fatigue import count_cycles, range_mean_matrix
from roadlab_core.fatigue.matrix_sum import sum_range_mean


def _matrix(x: np.ndarray, bins: int = 16) -> dict:
    return range_mean_matrix(count_cycles(x), bins, bins).to_dict()


def test_sum_keeps_every_cycle_and_puts_it_at_its_range_and_mean() -> None:
    t = np.arange(4000) / 200.0
    small = 0.01 * np.sin(2 * np.pi * 2.0 * t)  # 40 cycles of range 0.02 about 0
    large = 0.2 + 0.05 * np.sin(2 * np.pi * 1.0 * t)  # 20 cycles of range 0.1 about 0.2
    a, b = _matrix(small), _matrix(large)
    total = sum_range_mean([a, b])
    assert total is not None
    assert total.counts.sum() == pytest.approx(np.sum(a["counts"]) + np.sum(b["counts"]), rel=1e-12)
    assert total.row_edges[0] == 0.0 and total.row_edges[-1] == pytest.approx(
        max(a["row_edges"][-1], b["row_edges"][-1])
    )

    # the heaviest cells: small ranges about mean 0 and ranges near 0.1 about mean 0.2
    def heaviest(lo_r: float, hi_r: float) -> float:
        rows = (total.row_edges[:-1] < hi_r) & (total.row_edges[1:] > lo_r)
        i, j = np.unravel_index(np.argmax(np.where(rows[:, None], total.counts, -1)), total.counts.shape)
        return 0.5 * (total.col_edges[j] + total.col_edges[j + 1])

    width = total.col_edges[1] - total.col_edges[0]
    assert abs(heaviest(0.0, 0.05)) <= width and abs(heaviest(0.08, 0.12) - 0.2) <= width


def test_same_grid_adds_cell_by_cell_and_bad_input_is_refused() -> None:
    x = np.sin(np.linspace(0, 40 * np.pi, 8000))
    a = _matrix(x)
    total = sum_range_mean([a, a, a])
    assert total is not None
    np.testing.assert_allclose(total.counts, 3 * np.asarray(a["counts"]), atol=1e-9)
    assert sum_range_mean([]) is None
    with pytest.raises(InvalidInput, match="does not match"):
        sum_range_mean([{"row_edges": [0, 1], "col_edges": [0, 1], "counts": [[1, 2]]}])
    with pytest.raises(InvalidInput, match="not a range-mean"):
        sum_range_mean([{"counts": [[1]]}])
