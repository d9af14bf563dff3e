"""H1 FRF estimates against the exact response of known digital systems, within the Bendat-Piersol random error."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from roadlab_core.errors import InvalidInput
from roadlab_core.iteration import estimate_frf, merge_frf

FS = 1000.0


def second_order(fn_hz: float, zeta: float, gain: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Digital (bilinear, prewarped at fn) 2nd-order low-pass gain wn^2 / (s^2 + 2 zeta wn s + wn^2)."""
    wn = 2 * np.pi * fn_hz
    return signal.bilinear([gain * wn**2], [1.0, 2 * zeta * wn, wn**2], fs=FS)


def exact(b: np.ndarray, a: np.ndarray, f: np.ndarray) -> np.ndarray:
    return signal.freqz(b, a, worN=f, fs=FS)[1]


def normalised_errors(est, h_true, a, b):
    """(|H^| - |H|) / (|H| eps) and the phase error / eps on the lines with useful coherence."""
    eps = est.random_error()[:, a, b]
    h = est.h[:, a, b]
    # the formula is a small-error approximation (Bendat-Piersol: for eps < 0.2): lines with eps < 0.1
    ok = (est.frequency_hz > 2) & (est.coherence[:, a] > 0.2) & (eps < 0.1)
    mag = (np.abs(h[ok]) - np.abs(h_true[ok])) / (np.abs(h_true[ok]) * eps[ok])
    phase = np.angle(h[ok] / h_true[ok]) / eps[ok]
    return mag, phase, int(ok.sum())


def test_siso_second_order_within_the_random_error():
    rng = np.random.default_rng(11)
    b, a = second_order(50.0, 0.1)
    x = rng.standard_normal(200_000)  # 200 s of white noise
    clean = signal.lfilter(b, a, x)
    y = clean + 0.3 * np.std(clean) * rng.standard_normal(x.size)  # output noise: coherence < 1
    est = estimate_frf(x, y, FS, segment_s=1.0, overlap=0.0)
    assert est.n_averages == 200
    h_true = exact(b, a, est.frequency_hz)
    mag, phase, n = normalised_errors(est, h_true[:, None, None][:, 0, 0], 0, 0)
    assert n > 100
    # the random error is one standard deviation of |H^| / |H| (and of the phase, rad)
    assert 0.85 < np.std(mag) < 1.15
    assert 0.85 < np.std(phase) < 1.15
    assert abs(np.mean(mag)) < 0.2
    assert np.mean(np.abs(mag) < 3) > 0.99
    # coherence = signal / (signal + noise) per line: |H|^2 / (|H|^2 + noise variance), white unit x
    expected = np.abs(h_true) ** 2 / (np.abs(h_true) ** 2 + 0.09 * np.var(clean))
    # away from the resonance: there the window's leakage biases the coherence low (resolution
    # bias, 1 - g^2 = 0.014 at 50 Hz for 1 s segments and a 32 ms decay), which is not the random error
    sel = (est.frequency_hz > 2) & (est.frequency_hz < 200) & (np.abs(est.frequency_hz - 50) > 10)
    # (nearly) all within 3 x the coherence estimate's random error sqrt(2) (1 - g^2) / (|g| sqrt(n_d)) (B&P eq. 9.73)
    g2 = expected[sel]
    sigma = np.sqrt(2) * (1 - g2) / (np.sqrt(g2) * np.sqrt(est.n_averages)) * g2
    assert np.mean(np.abs(est.coherence[sel, 0] - g2) < 3 * sigma + 1e-3) > 0.97


def test_mimo_two_by_two_with_partial_coherence():
    rng = np.random.default_rng(5)
    filters = [[second_order(20.0, 0.2, 1.0), second_order(35.0, 0.15, 0.5)],
               [second_order(60.0, 0.1, 0.3), second_order(15.0, 0.3, 2.0)]]  # fmt: skip
    n = 240_000
    x = rng.standard_normal((n, 2))
    y = np.zeros((n, 2))
    for i in range(2):
        for j in range(2):
            y[:, i] += signal.lfilter(*filters[i][j], x[:, j])
        y[:, i] += 0.3 * np.std(y[:, i]) * rng.standard_normal(n)
    est = estimate_frf(x, y, FS, segment_s=1.0, overlap=0.0)
    all_mag, all_phase = [], []
    for i in range(2):
        for j in range(2):
            h_true = exact(*filters[i][j], est.frequency_hz)
            mag, phase, count = normalised_errors(est, h_true, i, j)
            assert count > 60
            all_mag.append(mag)
            all_phase.append(phase)
    mag, phase = np.concatenate(all_mag), np.concatenate(all_phase)
    assert 0.85 < np.std(mag) < 1.15
    assert 0.85 < np.std(phase) < 1.15
    assert np.mean(np.abs(mag) < 3) > 0.99


def test_overlap_and_merge_give_the_same_system():
    rng = np.random.default_rng(2)
    b, a = second_order(30.0, 0.2)
    x = rng.standard_normal(120_000)
    y = signal.lfilter(b, a, x) + 0.05 * rng.standard_normal(x.size)
    whole = estimate_frf(x, y, FS, segment_s=2.0, overlap=0.5)
    halves = merge_frf(
        [
            estimate_frf(x[:60_000], y[:60_000], FS, segment_s=2.0),
            estimate_frf(x[60_000:], y[60_000:], FS, segment_s=2.0),
        ]
    )
    assert halves.n_averages == 2 * 59
    sel = (whole.frequency_hz > 1) & (whole.frequency_hz < 100)
    h_true = exact(b, a, whole.frequency_hz[sel])
    for est in (whole, halves):
        eps = est.random_error()[sel, 0, 0]
        assert np.all(np.abs(np.abs(est.h[sel, 0, 0]) / np.abs(h_true) - 1.0) < 5 * eps + 0.005)


def test_bad_input_is_refused_with_a_reason():
    with pytest.raises(InvalidInput, match="same number of samples"):
        estimate_frf(np.zeros(100), np.zeros(90), FS, segment_s=0.05)
    with pytest.raises(InvalidInput, match="segment"):
        estimate_frf(np.zeros(100), np.zeros(100), FS, segment_s=1.0)
    with pytest.raises(InvalidInput, match="non-finite"):
        estimate_frf(np.full(100, np.nan), np.zeros(100), FS, segment_s=0.05)
