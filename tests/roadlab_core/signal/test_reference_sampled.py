"""Sampled displacement references: derivative accuracy against an analytic signal, CSV parsing, shaping."""

from __future__ import annotations

import numpy as np
import pytest

from roadlab_core.errors import InvalidInput
from roadlab_core.signal.reference import ShapingOptions, reference_from_table
from roadlab_core.signal.sampled_displacement import SampledDisplacement, read_displacement_csv

RNG = np.random.default_rng(20261212)
FREQS = RNG.uniform(0.5, 25.0, 30)
AMPS = 1e-3 / (FREQS / 2.0)  # road-like: falling with frequency
PHASES = RNG.uniform(0, 2 * np.pi, 30)


def analytic(t: np.ndarray, order: int) -> np.ndarray:
    """d^order/dt^order of sum X_i cos(w_i t + ph_i), exactly."""
    w = 2 * np.pi * FREQS
    return np.cos(np.outer(t, w) + PHASES + order * np.pi / 2) @ (AMPS * w**order)


def rel_err(est: np.ndarray, ref: np.ndarray) -> float:
    return float(np.abs(est - ref).max() / np.abs(ref).max())


def test_derivatives_match_an_analytic_band_limited_signal():
    fs, duration = 1000.0, 20.0
    t = np.arange(int(duration * fs) + 1) / fs
    sd = SampledDisplacement(t, analytic(t, 0))
    inner = np.linspace(0.05, duration - 0.05, 40_001)  # off the sample grid
    edge = np.r_[np.linspace(0.0, 0.05, 500), np.linspace(duration - 0.05, duration, 500)]
    documented = {0: 1e-6, 1: 1e-5, 2: 1e-4, 3: 1e-3}  # interior, fraction of the peak (module docstring)
    for order, tol in documented.items():
        assert rel_err(sd.displacement(inner, order), analytic(inner, order)) < tol, order
        ref_peak = np.abs(analytic(inner, order)).max()
        edge_err = np.abs(sd.displacement(edge, order) - analytic(edge, order)).max() / ref_peak
        assert edge_err < 20 * tol, order


def test_noise_is_smoothed_not_differentiated():
    fs, duration = 1000.0, 10.0
    t = np.arange(int(duration * fs) + 1) / fs
    clean = analytic(t, 0)
    noisy = clean + RNG.normal(0.0, 1e-6, t.size)  # 1 um position noise
    sd = SampledDisplacement(t, noisy)
    inner = np.linspace(0.2, duration - 0.2, 9001)
    assert rel_err(sd.displacement(inner, 3), analytic(inner, 3)) < 0.05  # ~3 % measured
    # a plain third finite difference of the same samples is far worse
    fd3 = np.diff(noisy, 3) * fs**3
    t3 = t[:-3] + 1.5 / fs
    keep = (t3 > 0.2) & (t3 < duration - 0.2)
    assert rel_err(fd3[keep], analytic(t3[keep], 3)) > 0.5


def test_low_sample_rate_and_non_uniform_samples():
    t = np.cumsum(RNG.uniform(0.5, 1.5, 2000)) / 100.0  # ~100 Hz, jittered
    sd = SampledDisplacement(t, analytic(t, 0), bandwidth_hz=10.0)
    assert sd.domain_s == (t[0], t[-1])
    # content above the 10 Hz band cannot survive 100 Hz sampling; the spline still interpolates smoothly
    assert np.all(np.isfinite(sd.displacement(np.linspace(t[0], t[-1], 5000), 3)))


@pytest.mark.parametrize(
    ("t", "x", "needle"),
    [
        (np.arange(5.0), np.zeros(5), "at least 16 samples"),
        (np.arange(100.0), np.zeros(99), "equal length"),
        (np.r_[np.arange(50.0), 49.0, np.arange(50.0, 99.0)] / 100, np.zeros(100), "strictly increasing"),
        (np.r_[np.arange(50.0), np.arange(80.0, 130.0)] / 1000, np.zeros(100), "gap"),
        (np.arange(100.0) / 100, np.r_[np.zeros(99), np.nan], "finite"),
    ],
)
def test_bad_samples_are_refused(t, x, needle):
    with pytest.raises(InvalidInput, match=needle):
        SampledDisplacement(t, x)


def _csv(rows: list[str]) -> bytes:
    return ("\n".join(rows) + "\n").encode()


def test_csv_parsing_variants_and_errors():
    t = np.arange(400) / 100.0
    body = [f"{a:.3f};{0.01 * np.sin(a):.6f};{0.01 * np.cos(a):.6f}" for a in t]
    table = read_displacement_csv(
        _csv(["# exported by a rig controller", "time_s;x_front_m;x_rear_m", *body])
    )
    np.testing.assert_allclose(table.t_s, np.round(t, 3))
    np.testing.assert_allclose(table.x_m[:, 1], np.round(0.01 * np.cos(t), 6))
    reordered = read_displacement_csv(_csv(["x_rear,t,x_front", "1,0,2", "3,1,4"]))
    np.testing.assert_array_equal(reordered.x_m, [[2, 1], [4, 3]])
    with pytest.raises(InvalidInput, match="no x_rear column"):
        read_displacement_csv(_csv(["t,x_front", "0,1"]))
    with pytest.raises(InvalidInput, match="row 3 is not numeric"):
        read_displacement_csv(_csv(["t,x_front,x_rear", "0,0,0", "0.1,abc,0"]))
    with pytest.raises(InvalidInput, match=r"strictly increasing \(row 4\)"):
        read_displacement_csv(_csv(["t,x_front,x_rear", "0,0,0", "0.1,0,0", "0.1,0,0"]))
    with pytest.raises(InvalidInput, match="header line and data"):
        read_displacement_csv(b"t,x_front,x_rear\n")
    with pytest.raises(InvalidInput, match="non-finite"):
        read_displacement_csv(_csv(["t,x_front,x_rear", "0,0,nan"]))


def test_reference_from_a_displacement_table():
    fs = 500.0
    t = np.arange(int(12 * fs) + 1) / fs
    rows = ["t,x_front,x_rear"] + [
        f"{float(a)!r},{float(0.03 + x)!r},{float(0.03 + y)!r}"
        for a, x, y in zip(t, analytic(t, 0), analytic(t - 0.1, 0), strict=True)
    ]
    table = read_displacement_csv(_csv(rows))
    ref = reference_from_table(table, options=ShapingOptions(scale_to_velocity=True))
    s = ref.sample(1000.0)
    env = ref.envelope
    assert ref.duration_s == pytest.approx(12.0)
    np.testing.assert_allclose(s.x_m[[0, -1]], env.mid_stroke_m, atol=1e-15)
    assert np.abs(s.v_m_s).max() <= env.max_velocity_m_s
    # between the fades: mid + scale * (signal - its mean); the 0.03 m offset is gone
    tau = np.array([3.0, 6.0, 9.0])
    expected = env.mid_stroke_m + ref.scale * (analytic(tau, 0) - ref.offset_m[0] + 0.03)
    np.testing.assert_allclose(ref.evaluate(tau)[0, :, 0], expected, atol=2e-6 * ref.scale)
    np.testing.assert_allclose(ref.evaluate(tau)[3, :, 0], ref.scale * analytic(tau, 3), rtol=2e-3, atol=1e-3)


def test_banded_lsq_spline_matches_scipys_make_lsq_spline() -> None:
    """Oracle: scipy's make_lsq_spline (quadratic cost, issue 15) on a table small enough for it."""
    from scipy.interpolate import make_lsq_spline

    from roadlab_core.signal.sampled_displacement import SampledDisplacement

    rng = np.random.default_rng(15)
    t = np.arange(0.0, 6.0, 1e-3)
    x = (
        0.01 * np.sin(2 * np.pi * 3 * t)
        + 0.002 * np.sin(2 * np.pi * 17 * t)
        + 1e-6 * rng.standard_normal(t.size)
    )
    ours = SampledDisplacement(t, x)
    knots = ours._spline.t
    scipys = make_lsq_spline(t, x, knots, k=7)
    np.testing.assert_allclose(ours._spline.c, scipys.c, rtol=0, atol=1e-12)
    for order in range(4):
        expected = scipys.derivative(order)(t) if order else scipys(t)
        scale = float(np.max(np.abs(expected)))
        np.testing.assert_allclose(ours.displacement(t, order), expected, rtol=0, atol=1e-9 * scale)


def test_a_long_table_costs_linear_time() -> None:
    """200 s at 1 kHz (2e5 samples): was about 60 s with make_lsq_spline (quadratic); now well under 10 s."""
    import time

    from roadlab_core.signal.sampled_displacement import SampledDisplacement

    t = np.arange(0.0, 200.0, 1e-3)
    started = time.perf_counter()
    SampledDisplacement(t, 0.01 * np.sin(2 * np.pi * 2 * t))
    assert time.perf_counter() - started < 10.0


def test_a_long_table_costs_linear_memory() -> None:
    """Timing-free check of the linear algorithm: the peak memory traced while splining a table
    grows in proportion to its length (4x the samples: 4x the bytes; a dense normal matrix, or
    anything quadratic, would give 16x)."""
    import tracemalloc

    from roadlab_core.signal.sampled_displacement import SampledDisplacement

    def peak_bytes(n: int) -> int:
        t = np.arange(n) * 1e-3
        x = 0.01 * np.sin(2 * np.pi * 2 * t)
        tracemalloc.start()
        try:
            SampledDisplacement(t, x)
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    small, large = peak_bytes(20_000), peak_bytes(80_000)
    assert 3.0 < large / small < 5.0, (small, large)
    assert large / 80_000 < 1024  # bytes per sample: O(N k) with k = 7, no O(N^2) term
