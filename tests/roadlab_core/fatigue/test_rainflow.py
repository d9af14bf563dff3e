"""Rainflow counting against the oracles: ASTM E1049-85's worked example, rfcnt's long series, the `rainflow` library."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import rainflow  # second library (MIT, ASTM E1049-85 3-point), an independent implementation

from roadlab_core.errors import InvalidInput
from roadlab_core.fatigue import (
    CountSettings,
    Woehler,
    count_cycles,
    from_to_matrix,
    miner_damage,
    pseudo_damage,
    range_mean_matrix,
)

ASTM = [-2, 1, -3, 5, -1, 3, -4, 4, -2]
ASTM_CYCLES = {3.0: 0.5, 4.0: 1.5, 6.0: 0.5, 8.0: 1.0, 9.0: 0.5}  # ASTM E1049-85's worked example
RFCNT = dict(class_count=100, class_width=50.0, class_offset=-2025.0, hysteresis=50.0)


@pytest.fixture(scope="module")
def long_series(shared_data: Path) -> np.ndarray:
    return np.loadtxt(shared_data / "rainflow" / "rfcnt_long_series.csv")


def _hist(c) -> dict[float, float]:
    return {round(float(r), 9): float(n) for r, n in zip(c.ranges, c.counts, strict=True)}


@pytest.mark.parametrize("method", ["astm", "four-point"])
def test_astm_worked_example(method: str) -> None:
    c = count_cycles(ASTM, CountSettings(method=method, residue="half"))
    assert _hist(c) == ASTM_CYCLES
    assert c.cycles == 4.0
    assert pseudo_damage(c.ranges, c.counts, 3) == pytest.approx(1094.0, rel=1e-12)
    assert pseudo_damage(c.ranges, c.counts, 5) == pytest.approx(67838.0, rel=1e-12)
    assert pseudo_damage(c.ranges, c.counts, 5, basis="amplitude") == pytest.approx(67838.0 / 32, rel=1e-12)


def test_residue_methods_on_the_worked_example() -> None:
    s = dict(method="four-point", class_width=1.0, class_offset=-4.5, hysteresis=0.5)
    none = count_cycles(ASTM, CountSettings(residue="none", **s))
    half = count_cycles(ASTM, CountSettings(residue="half", **s))
    full = count_cycles(ASTM, CountSettings(residue="full", **s))
    assert _hist(none) == {4.0: 1.0}  # the one closed cycle (-1, 3)
    np.testing.assert_array_equal(none.residue, [-2, 1, -3, 5, -4, 4, -2])
    assert full.cycles - none.cycles == pytest.approx(2 * (half.cycles - none.cycles))
    rep = count_cycles(ASTM, CountSettings(residue="repeated", **s))
    # by hand, 4-point on the residue followed by itself (joined at -2):
    # -2 1 -3 5 -4 4 -2 1 -3 ... closes (-2, 1) range 3 when -3 arrives, then (4, -3) range 7 when 5
    # arrives, then (-4, 5) range 9 when -4 arrives; with the closed (-1, 3) of the first pass:
    assert _hist(rep) == {3.0: 1.0, 4.0: 1.0, 7.0: 1.0, 9.0: 1.0}


def test_rfcnt_long_series_oracle(long_series: np.ndarray) -> None:
    c = count_cycles(long_series, CountSettings(method="four-point", residue="none", **RFCNT))
    assert c.cycles == 640.0
    np.testing.assert_allclose(
        c.residue, [0, 142, -609, 2950, -2000, 2159, 1894, 2101, 1991, 2061], atol=1e-9
    )
    curve = Woehler(s_d=1000.0, n_d=1e7, k=5.0, basis="amplitude")  # S_x = 1000, N_x = 1e7
    assert miner_damage(c.ranges, c.counts, curve) == pytest.approx(1.14856e-07, rel=1e-5)
    rep = count_cycles(long_series, CountSettings(method="four-point", residue="repeated", **RFCNT))
    assert miner_damage(rep.ranges, rep.counts, curve) == pytest.approx(9.8934e-06, rel=1e-4)


def test_haibach_and_original_miner_rules(long_series: np.ndarray) -> None:
    import rfcnt

    c = count_cycles(long_series, CountSettings(method="four-point", residue="none", **RFCNT))
    curve = Woehler(s_d=1000.0, n_d=1e7, k=5.0)
    # rfcnt's own damage with the second slope 2k - 1 below the knee (Haibach)
    ref = rfcnt.rfc(long_series, residual_method=rfcnt.ResidualMethod.NONE, spread_damage=rfcnt.SDMethod.NONE,
                    wl=dict(sx=1000.0, nx=1e7, k=5.0, k2=9.0), **RFCNT)["damage"]  # fmt: skip
    assert miner_damage(c.ranges, c.counts, curve, "haibach") == pytest.approx(ref, rel=1e-10)
    elementary = miner_damage(c.ranges, c.counts, curve, "elementary")
    original = miner_damage(c.ranges, c.counts, curve, "original")
    assert original < miner_damage(c.ranges, c.counts, curve, "haibach") < elementary
    amp = c.ranges / 2
    assert original == pytest.approx(np.sum(c.counts[amp >= 1000] * (amp[amp >= 1000] / 1000) ** 5 / 1e7))


def _rainflow_lib(x: np.ndarray) -> tuple[dict[float, float], list[tuple[float, float, float]]]:
    hist: Counter[float] = Counter()
    cycles = []
    for rng_, mean, n, _i0, _i1 in rainflow.extract_cycles(x.tolist()):
        if rng_ > 0:
            hist[float(rng_)] += n
            cycles.append((float(rng_), float(mean), float(n)))
    return dict(hist), cycles


@pytest.mark.parametrize("method", ["astm", "four-point"])
def test_same_cycles_as_the_rainflow_library_on_integer_loads(method: str) -> None:
    rng = np.random.default_rng(7)
    for _ in range(200):
        x = rng.integers(-30, 31, size=int(rng.integers(3, 120))).astype(float)
        if np.ptp(x) == 0:
            continue
        c = count_cycles(
            x, CountSettings(method=method, class_width=1.0, class_offset=x.min() - 0.5, hysteresis=0.5)
        )
        ref, _ = _rainflow_lib(x)
        assert _hist(c) == ref


def test_damage_close_to_the_rainflow_library_on_a_random_float_road() -> None:
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.normal(size=20000)) + 5 * np.sin(np.arange(20000) * 0.07)
    ref, cycles = _rainflow_lib(x)
    r = np.array(list(ref.keys()))
    n = np.array(list(ref.values()))
    c = count_cycles(x, CountSettings(class_count=1024, hysteresis=0.0))
    for k in (3, 5, 8):  # classed ranges (1024 classes) against the library's exact ones
        assert pseudo_damage(c.ranges, c.counts, k) == pytest.approx(pseudo_damage(r, n, k), rel=1e-3)
    # classed counting is exactly the library's count of the class-quantised load
    w, off = c.classes.width, c.classes.offset
    quantised, _ = _rainflow_lib(np.floor((x - off) / w))
    assert {round(float(rr) / w): nn for rr, nn in zip(c.ranges, c.counts, strict=True)} == quantised
    # range-mean matrix against a histogram of the library's exact cycles
    m = range_mean_matrix(c, 8, 8)
    assert m.counts.sum() == pytest.approx(c.cycles)
    rr, mm, nn = (np.array(v) for v in zip(*cycles, strict=True))
    big = rr > 4 * w  # cycles within a few classes are where classing changes the count
    h, _, _ = np.histogram2d(rr[big], mm[big], bins=(m.row_edges, m.col_edges), weights=nn[big])
    assert np.abs(m.counts[1:] - h[1:]).sum() / nn[big].sum() < 0.02  # rows above the smallest range bin


def test_hysteresis_gate_drops_small_reversals() -> None:
    t = np.arange(4000) / 1000
    big = 10 * np.sin(2 * np.pi * 2 * t)
    noise = 0.05 * np.sin(2 * np.pi * 97 * t)
    gated = count_cycles(big + noise, CountSettings(hysteresis=0.5))
    clean = count_cycles(big, CountSettings(hysteresis=0.5))
    raw = count_cycles(big + noise, CountSettings(hysteresis=0.0, class_count=1024))
    assert gated.cycles == pytest.approx(clean.cycles, abs=0.5)
    assert raw.cycles > 3 * clean.cycles  # the ripple adds reversals near every peak


def test_matrices_hold_every_cycle() -> None:
    c = count_cycles(ASTM, CountSettings(class_width=1.0, class_offset=-4.5))
    ft = from_to_matrix(c, bins=10)
    assert ft.counts.sum() == pytest.approx(4.0)
    # cycle (-1 -> 3) is the one closed cycle: bin edges -4.5..5.5 width 1
    assert ft.counts[3, 7] >= 1.0
    rm = range_mean_matrix(c, range_bins=10, mean_bins=10)
    assert rm.counts.sum() == pytest.approx(4.0)
    assert rm.counts[9].sum() == pytest.approx(0.5)  # the range-9 half cycle (-4 .. 5) in the top range bin
    assert rm.to_dict()["rows"] == "range"


def test_settings_reported_as_used() -> None:
    c = count_cycles(ASTM)
    s = c.settings_dict()
    assert s["method"] == "astm" and s["residue"] == "half" and s["class_count"] == 1000
    assert s["class_width"] == pytest.approx(9 / 999) and s["hysteresis"] == s["class_width"]
    assert s["counting_library"].startswith("rfcnt ")


def test_constant_signal_has_no_cycles() -> None:
    c = count_cycles(np.full(100, 3.0))
    assert c.cycles == 0.0 and pseudo_damage(c.ranges, c.counts, 5) == 0.0


@pytest.mark.parametrize(
    ("series", "settings", "match"),
    [
        ([1.0, np.nan, 2.0], None, "non-finite value at sample 1"),
        ([1.0], None, "at least 2 samples"),
        ([[1.0, 2.0]], None, "one-dimensional"),
        (ASTM, dict(method="5-point"), "method"),
        (ASTM, dict(residue="half-ish"), "residue"),
        (ASTM, dict(hysteresis=-1.0), "hysteresis"),
        (ASTM, dict(class_count=1), "class count"),
        (ASTM, dict(class_width=1.0, class_offset=0.0), "do not cover"),
        (ASTM, dict(class_width=1e-6), "classes, at most"),
    ],
)
def test_bad_input_is_refused_with_the_reason(series, settings, match: str) -> None:
    with pytest.raises(InvalidInput, match=match):
        count_cycles(series, CountSettings(**settings) if settings else None)
