"""Harmonic fits: recovery of known tones, estimated vs FFT-bins, R^2 vs K, calculus of the fitted series."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import integrate
from scipy import signal as sps

from roadlab_core.errors import InvalidInput
from roadlab_core.signal.fit_quality import amplitude_spectrum, fit_spectra, quality_report
from roadlab_core.signal.harmonic import HarmonicSeries
from roadlab_core.signal.harmonic_fit import (
    fit_estimated,
    fit_fft_bins,
    fit_harmonics,
    fit_to_target_r2,
    metrics,
)
from roadlab_core.signal.preprocess import preprocess

FS = 256.0
T_S = 10.0
BIN_HZ = 1.0 / T_S
# off-grid tones (Hz, amplitude m/s^2, phase rad): none sits on the 0.1 Hz FFT grid
TONES = [(2.137, 3.0, 0.4), (5.481, 2.0, 1.9), (9.0333, 4.0, -0.7), (13.06, 1.5, 2.5), (19.777, 1.0, -2.0)]


def _synthetic(noise: float = 0.2, seed: int = 0, t0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    t = t0 + np.arange(int(T_S * FS)) / FS
    y = sum(a * np.cos(2 * np.pi * f * t + p) for f, a, p in TONES)
    return t, y + noise * np.random.default_rng(seed).standard_normal(t.size)


@pytest.mark.parametrize("t0", [0.0, 1234.5])
def test_estimated_fit_recovers_off_grid_frequencies_and_amplitudes(t0: float) -> None:
    t, y = _synthetic(t0=t0)
    fit = fit_estimated(t, y, len(TONES), band_hz=(0.5, 25.0))
    assert fit.series.t0_s == t0
    true_f = np.array([f for f, _, _ in TONES])
    np.testing.assert_allclose(fit.series.frequencies_hz, true_f, atol=0.02 * BIN_HZ)  # far below one bin
    np.testing.assert_allclose(fit.series.amplitudes, [a for _, a, _ in TONES], rtol=0.02)
    # the phases too: the fitted series reproduces the noise-free signal (t0 far from 0 stays conditioned)
    clean = sum(a * np.cos(2 * np.pi * f * t + p) for f, a, p in TONES)
    assert np.sqrt(np.mean((fit.series.acceleration(t) - clean) ** 2)) < 0.05
    assert fit.r2 > 0.99
    # the metrics agree with an independent evaluation of the returned series
    r2, rmse, mae = metrics(y, fit.series.acceleration(t))
    assert (
        fit.r2 == pytest.approx(r2, abs=1e-9)
        and fit.rmse == pytest.approx(rmse)
        and fit.mae == pytest.approx(mae)
    )
    assert fit.rmse == pytest.approx(0.2, rel=0.1)  # what is left is the noise


def test_amplitudes_are_the_least_squares_solution_for_the_chosen_frequencies() -> None:
    t, y = _synthetic(noise=1.0, seed=5)
    fit = fit_estimated(t, y, 12, band_hz=(0.5, 25.0))
    w = 2 * np.pi * fit.series.frequencies_hz
    tt = t - t[0]
    design = np.hstack([np.cos(np.outer(tt, w)), np.sin(np.outer(tt, w))])
    coef = np.linalg.lstsq(design, y, rcond=None)[0]
    np.testing.assert_allclose(fit.series.cos, coef[:12], atol=1e-8)
    np.testing.assert_allclose(fit.series.sin, coef[12:], atol=1e-8)


def test_estimated_beats_fft_bins_on_off_bin_tones() -> None:
    t, y = _synthetic(noise=0.05)
    k = len(TONES)
    base = fit_fft_bins(t, y, k, band_hz=(0.5, 25.0))
    est = fit_estimated(t, y, k, band_hz=(0.5, 25.0))
    assert base.method == "fft-bins" and est.method == "estimated"
    assert np.allclose(base.series.frequencies_hz / BIN_HZ, np.round(base.series.frequencies_hz / BIN_HZ))
    assert est.r2 > 0.999
    assert est.r2 > base.r2 + 0.05
    assert est.rmse < base.rmse / 3


@pytest.mark.parametrize("method", ["estimated", "fft-bins"])
def test_r2_vs_k_is_monotone_and_ends_at_r2(method: str) -> None:
    rng = np.random.default_rng(7)
    t = np.arange(int(8 * FS)) / FS
    y = sps.sosfiltfilt(sps.butter(4, [2, 20], "bandpass", fs=FS, output="sos"), rng.standard_normal(t.size))
    fit = fit_harmonics(t, y, 30, method=method, band_hz=(0.5, 25.0))
    assert fit.r2_vs_k.shape == (30,)
    assert np.all(np.diff(fit.r2_vs_k) >= -1e-9)
    assert fit.r2_vs_k[-1] == pytest.approx(fit.r2)
    assert 0 < fit.r2_vs_k[0] < fit.r2 < 1


def test_frequencies_stay_inside_the_band() -> None:
    t, y = _synthetic(noise=0.5)
    fit = fit_estimated(t, y, 40, band_hz=(4.0, 15.0))
    assert np.all(fit.series.frequencies_hz >= 4.0) and np.all(fit.series.frequencies_hz <= 15.0)
    base = fit_fft_bins(t, y, 40, band_hz=(4.0, 15.0))
    assert np.all(base.series.frequencies_hz >= 4.0) and np.all(base.series.frequencies_hz <= 15.0)


def test_fit_to_target_r2_picks_the_smallest_k() -> None:
    t, y = _synthetic(noise=0.3)
    fit = fit_to_target_r2(t, y, 0.95, 50, band_hz=(0.5, 25.0))
    assert fit.reached_target and fit.target_r2 == 0.95
    assert fit.r2 >= 0.95
    # the three strongest tones (4, 3, 2 m/s^2) carry 29/32.25 = 0.90 of the power: not enough
    assert fit.k == 4
    assert fit.r2_vs_k[-2] < 0.95
    unreachable = fit_to_target_r2(t, y, 0.9999, 6, band_hz=(0.5, 25.0))
    assert unreachable.k == 6 and unreachable.reached_target is False


def test_series_derivatives_match_finite_differences() -> None:
    t, y = _synthetic(noise=0.2)
    series = fit_estimated(t, y, 8, band_hz=(0.5, 25.0)).series
    tc = np.linspace(1.0, 9.0, 400)
    h = 1e-5
    for kind in ("acceleration", "displacement"):
        f = getattr(series, kind)
        for order in range(3):
            fd = (f(tc + h, order) - f(tc - h, order)) / (2 * h)
            scale = np.max(np.abs(f(tc, order + 1)))
            np.testing.assert_allclose(fd, f(tc, order + 1), atol=1e-6 * scale)
    np.testing.assert_allclose(series.displacement(tc, 2), series.acceleration(tc), atol=1e-12)


def test_double_integral_matches_numerical_integration_after_high_pass() -> None:
    t, y = _synthetic(noise=0.2)
    series = fit_estimated(t, y, 8, band_hz=(0.5, 25.0)).series
    fine_fs = 2000.0
    tf = np.arange(0.0, 60.0, 1.0 / fine_fs)  # a long stretch of the fitted (periodic-free) series
    a = series.acceleration(tf)
    v = integrate.cumulative_trapezoid(a, tf, initial=0.0)
    x = integrate.cumulative_trapezoid(v, tf, initial=0.0)
    # integration constants and drift (a t + b) removed by a zero-phase high-pass below the lowest tone
    sos = sps.butter(4, 0.8, "highpass", fs=fine_fs, output="sos")
    x_num = sps.sosfiltfilt(sos, sps.detrend(x))
    core = slice(int(15 * fine_fs), int(45 * fine_fs))
    x_analytic = series.displacement(tf[core])
    rms = np.sqrt(np.mean(x_analytic**2))
    assert np.sqrt(np.mean((x_num[core] - x_analytic) ** 2)) < 0.02 * rms


def test_series_round_trips_through_json_exactly() -> None:
    t, y = _synthetic()
    series = fit_estimated(t, y, 5, band_hz=(0.5, 25.0)).series
    back = HarmonicSeries.from_dict(json.loads(json.dumps(series.to_dict())))
    np.testing.assert_array_equal(back.frequencies_hz, series.frequencies_hz)
    np.testing.assert_array_equal(back.acceleration(t), series.acceleration(t))


def test_spectra_show_the_fitted_lines_in_physical_units() -> None:
    t = np.arange(int(T_S * FS)) / FS
    y = 3.0 * np.cos(2 * np.pi * 5.0 * t) + 0.01 * np.random.default_rng(9).standard_normal(t.size)
    f, amp = amplitude_spectrum(y, FS)
    assert f[np.argmax(amp)] == pytest.approx(5.0) and amp.max() == pytest.approx(3.0, rel=1e-3)
    fit = fit_estimated(t, y, 1, band_hz=(0.5, 25.0))
    spectra = fit_spectra(y, fit.series.acceleration(t), FS, max_points=200)
    assert spectra.frequencies_hz.size <= 200 and spectra.decimation == 7
    peak = int(np.argmax(spectra.measured))
    assert spectra.frequencies_hz[peak] == pytest.approx(5.0, abs=0.4)
    assert spectra.fitted[peak] == pytest.approx(3.0, rel=1e-3)
    assert spectra.residual.max() < 0.01
    report = quality_report(t, y, fit.series, r2_vs_k=fit.r2_vs_k).to_dict()
    json.dumps(report)
    assert report["coefficients"][0]["displacement_amplitude"] == pytest.approx(
        3.0 / (2 * np.pi * 5) ** 2, rel=1e-3
    )


@pytest.mark.parametrize(
    ("args", "reason"),
    [
        ({"k": 1281}, "2K\\+1"),
        ({"k": 0}, "positive integer"),
        ({"band_hz": (0.5, 128.0)}, "Nyquist"),
        ({"band_hz": (-1.0, 20.0)}, "0 < low < high"),
    ],
)
def test_bad_fit_parameters_raise_bad_input(args: dict, reason: str) -> None:
    t = np.arange(2560) / FS
    y = np.sin(2 * np.pi * 5 * t)
    for method in ("estimated", "fft-bins"):
        with pytest.raises(InvalidInput, match=reason):
            fit_harmonics(t, y, **{"k": 3, "method": method, **args})
    t_irregular = t.copy()
    t_irregular[100] += 0.001
    with pytest.raises(InvalidInput, match="uniformly sampled"):
        fit_estimated(t_irregular, y, 3)
    with pytest.raises(InvalidInput, match="FFT bins"):
        fit_fft_bins(t, y, 300, band_hz=(1.0, 2.0))
    with pytest.raises(InvalidInput, match="cannot be resolved"):
        fit_estimated(t, y, 30, band_hz=(1.0, 2.0))  # 10 s x 1 Hz: at most 21 frequencies
    with pytest.raises(InvalidInput, match="unknown fit method"):
        fit_harmonics(t, y, 3, method="magic")


def test_belgian_block_front_channel_reaches_the_paper_quality(shared_data) -> None:
    from server.recordings.readers import read_recording

    path = shared_data / "belgian-block-rpc3" / "belgian_block_20kph_pass02.rsp"
    channel = read_recording(path, path.name).channel("WFT1@LF_Z_Acceler.RN_1")
    pre = preprocess(channel.samples, channel.sample_rate_hz, start_s=0.0, end_s=10.0)
    est = fit_estimated(pre.time_s, pre.samples, 72, band_hz=(0.5, 25.0))
    base = fit_fft_bins(pre.time_s, pre.samples, 72, band_hz=(0.5, 25.0))
    assert est.k == base.k == 72
    assert est.r2 >= 0.945  # paper Table 1's worst road
    assert est.r2 > base.r2 + 0.01
    assert est.rmse < base.rmse


def test_refinement_kernels_match_slow_numpy_twins() -> None:
    from roadlab_core.signal._dtft import _cos_sin_into, _projection_energy

    rng = np.random.default_rng(11)
    n, dt = 15_360, 1.0 / FS
    t = np.arange(n) * dt
    r = 2 * np.cos(2 * np.pi * 3.33 * t + 0.4) + 0.3 * rng.standard_normal(n)
    for f in (0.51, 3.3, 24.9):
        w = 2 * np.pi * f
        design = np.column_stack([np.cos(w * t), np.sin(w * t)])
        projected = design @ np.linalg.lstsq(design, r, rcond=None)[0]
        energy, grad, curv = _projection_energy(r, w, dt)
        assert energy == pytest.approx(projected @ projected, rel=1e-9)
        h = 1e-6
        e_plus, g_plus, _ = _projection_energy(r, w + h, dt)
        e_minus, g_minus, _ = _projection_energy(r, w - h, dt)
        assert grad == pytest.approx((e_plus - e_minus) / (2 * h), rel=1e-4, abs=1e-6 * abs(energy))
        assert curv == pytest.approx((g_plus - g_minus) / (2 * h), rel=1e-4)
        c, s = np.empty(n), np.empty(n)
        _cos_sin_into(w, dt, c, s)
        np.testing.assert_allclose(c, np.cos(w * t), atol=1e-11)
        np.testing.assert_allclose(s, np.sin(w * t), atol=1e-11)
