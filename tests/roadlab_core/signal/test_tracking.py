"""Tracking metrics against slow obvious implementations and known transfer functions."""

from __future__ import annotations

import numpy as np
import pytest

from roadlab_core.signal.tracking import (
    error_histogram,
    frequency_response,
    recording_metrics,
    recording_report,
    tracking_metrics,
)
from roadlab_core.wire.run_recording import RunRecording


def test_table3_metrics_match_loops() -> None:
    rng = np.random.default_rng(0)
    r = 0.06 + 0.01 * np.sin(np.linspace(0, 20, 3000))
    x = r + 1e-4 * rng.normal(size=r.size) + 2e-5
    u = rng.normal(size=r.size)
    m = tracking_metrics(r, x, u)
    e = [ri - xi for ri, xi in zip(r, x, strict=True)]
    n = len(e)
    mean = sum(e) / n
    assert m.rmse_m == pytest.approx((sum(v * v for v in e) / n) ** 0.5, rel=1e-12)
    assert m.max_error_m == pytest.approx(max(abs(v) for v in e), rel=1e-12)
    assert m.std_error_m == pytest.approx((sum((v - mean) ** 2 for v in e) / n) ** 0.5, rel=1e-12)
    assert m.mean_error_m == pytest.approx(mean, rel=1e-12)
    assert m.u_rms_v == pytest.approx((sum(v * v for v in u) / n) ** 0.5, rel=1e-12)
    rr = (sum((v - sum(r) / n) ** 2 for v in r) / n) ** 0.5
    assert m.relative_rmse == pytest.approx(m.rmse_m / rr, rel=1e-12)


def test_frequency_response_of_a_gain_and_delay() -> None:
    rate = 1000.0
    rng = np.random.default_rng(1)
    r = np.convolve(rng.normal(size=40000), np.ones(5) / 5, mode="same")  # broadband
    delay = 3  # samples
    x = 0.8 * np.roll(r, delay)
    fr = frequency_response(r, x, rate, f_max_hz=25.0, segment_s=2.0)
    assert fr.frequency_hz.max() <= 25.0 and fr.frequency_hz.min() > 0
    np.testing.assert_allclose(fr.amplitude_ratio, 0.8, rtol=0.02)
    np.testing.assert_allclose(fr.phase_deg, -360.0 * fr.frequency_hz * delay / rate, atol=1.0)
    assert np.all(fr.coherence > 0.95)


def test_histogram_is_symmetric_and_complete() -> None:
    e = np.array([-2e-3, -1e-3, 0.0, 0.5e-3, 1e-3])
    h = error_histogram(e, bins=4)
    assert h.counts.sum() == e.size
    assert h.edges_m[0] == -2e-3 and h.edges_m[-1] == 2e-3


def test_bad_input_and_recording_helpers() -> None:
    with pytest.raises(ValueError):
        tracking_metrics([0.0, 1.0], [0.0], [0.0, 0.0])
    with pytest.raises(ValueError):
        tracking_metrics([0.0, np.nan], [0.0, 0.0], [0.0, 0.0])
    n = 2000
    t = np.arange(n) / 1000
    ref = np.stack([0.06 + 0.01 * np.sin(2 * np.pi * 3 * t)] * 2, axis=1)
    rec = RunRecording(t_s=t, ref_x_m=ref, ref_v_m_s=ref * 0, ref_a_m_s2=ref * 0, x_m=ref - 1e-4,
                       p_a_pa=ref * 0, p_b_pa=ref * 0, u_v=ref * 0 + 1.0)  # fmt: skip
    m = recording_metrics(rec)
    assert m["front"].rmse_m == pytest.approx(1e-4) and m["rear"].u_rms_v == pytest.approx(1.0)
    rep = recording_report(rec)
    assert set(rep) == {"front", "rear"} and "frequency_response" in rep["front"]
