"""The drive update on known models: (1 - alpha)^k with a perfect model, 0.6723^k with a wrong one; limits; the inverse."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from roadlab_core.errors import InvalidInput
from roadlab_core.iteration import (
    DriveLimits,
    InverseModel,
    StopRules,
    band_weight,
    drive_update,
    estimate_frf,
    iterate,
    regularised_inverse,
)

FS = 1000.0
N = 8000  # one 8 s period
BAND = (2.0, 40.0)


def known_h(f: np.ndarray) -> np.ndarray:
    """A coupled 2 x 2 system of 2nd-order paths on the frequency lines f (F, 2, 2)."""

    def path(fn: float, zeta: float, gain: float) -> np.ndarray:
        wn = 2 * np.pi * fn
        b, a = signal.bilinear([gain * wn**2], [1.0, 2 * zeta * wn, wn**2], fs=FS)
        return signal.freqz(b, a, worN=f, fs=FS)[1]

    h = np.empty((f.size, 2, 2), dtype=complex)
    h[:, 0, 0], h[:, 0, 1] = path(12.0, 0.2, 1.0), path(25.0, 0.3, 0.3)
    h[:, 1, 0], h[:, 1, 1] = path(30.0, 0.25, 0.2), path(16.0, 0.15, 1.5)
    return h


F_LINES = np.fft.rfftfreq(N, 1 / FS)
H = known_h(F_LINES)


def play(drive: np.ndarray) -> np.ndarray:
    """The known plant, acting on one period (circular): Y(f) = H(f) D(f)."""
    spec = np.fft.rfft(drive, axis=0)
    return np.fft.irfft(np.einsum("fpm,fm->fp", H, spec), n=N, axis=0)


def band_limited_target(seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    spec = np.zeros((F_LINES.size, 2), dtype=complex)
    f, (lo, hi) = F_LINES, BAND
    sel = (f > lo * 1.05) & (f < hi * 0.95)
    spec[sel] = np.exp(2j * np.pi * rng.random((sel.sum(), 2)))
    drive = np.fft.irfft(spec, n=N, axis=0)
    return play(drive)


def model_inverse(model: np.ndarray) -> InverseModel:
    return InverseModel(
        F_LINES, np.linalg.inv(model), band_weight(F_LINES, BAND, 0.0), BAND, "exact", 0.0, 0.0
    )


def errors(result) -> list[float]:
    return [s.worst_rms_error for s in result.steps]


@pytest.mark.parametrize(("alpha", "expected"), [(0.3, 7), (0.5, 4), (0.7, 2), (0.9, 1)])
def test_perfect_model_from_zero_drive_reaches_ten_percent_in_the_known_count(alpha, expected):
    r = band_limited_target()
    stop = StopRules(
        rms_error=0.1 + 1e-9, max_iterations=20, min_improvement=0.0
    )  # "10 %": 1e-9 for rounding
    result = iterate(
        play,
        r,
        model_inverse(H),
        FS,
        alpha=alpha,
        first_level=None,
        stop=stop,
        periodic=True,
        damage_slopes=(),
    )
    e = errors(result)
    assert e[0] == pytest.approx(1.0)  # D0 = 0: the whole target is the error
    np.testing.assert_allclose(e, (1 - alpha) ** np.arange(len(e)), rtol=1e-9, atol=1e-12)
    assert len(result.steps) - 1 == expected
    assert result.converged and result.stop_reason == "every target met"


def test_wrong_model_error_ratio_is_0_6723_per_iteration():
    r = band_limited_target(seed=8)
    model = 1.2 * H * np.exp(-1j * math.radians(30.0))
    stop = StopRules(rms_error=1e-6, max_iterations=8, min_improvement=0.0)
    result = iterate(
        play,
        r,
        model_inverse(model),
        FS,
        alpha=0.5,
        first_level=None,
        stop=stop,
        periodic=True,
        damage_slopes=(),
    )
    e = np.array(errors(result))
    ratio = abs(1 - 0.5 / 1.2 * np.exp(1j * math.radians(30.0)))
    assert ratio == pytest.approx(0.6723, abs=5e-5)
    np.testing.assert_allclose(e[1:] / e[:-1], ratio, rtol=1e-9)
    assert len(e) == 9 and not result.converged


def test_identified_inverse_converges_on_the_same_plant():
    """Identify H with noise (non-periodic records, padded inverse), then iterate on the plant."""
    rng = np.random.default_rng(1)
    noise = rng.standard_normal((60 * N // 8, 2))
    reps = noise.shape[0] // N
    y = np.concatenate([play(noise[i * N : (i + 1) * N]) for i in range(reps)])
    frf = estimate_frf(noise[: reps * N], y, FS, segment_s=1.0)
    inv = regularised_inverse(frf, BAND, regularisation=0.01, min_coherence=0.5, taper=0.0)
    r = band_limited_target(seed=4)
    result = iterate(
        play,
        r,
        inv,
        FS,
        alpha=0.7,
        first_level=0.5,
        stop=StopRules(rms_error=0.02, max_iterations=8),
        periodic=True,
        damage_slopes=(),
    )
    assert result.converged, errors(result)
    assert len(result.steps) <= 6


def test_limits_shorten_the_step_and_hold():
    r = band_limited_target()
    inv = model_inverse(H)
    full = drive_update(np.zeros((N, 2)), r, np.zeros_like(r), inv, FS, alpha=1.0, periodic=True)
    v_peak = float(np.max(np.abs(np.gradient(full.drive, 1 / FS, axis=0))))
    limits = DriveLimits(max_abs=None, max_velocity=0.5 * v_peak)
    limited = drive_update(
        np.zeros((N, 2)), r, np.zeros_like(r), inv, FS, alpha=1.0, limits=limits, periodic=True
    )
    assert limited.gain == pytest.approx(0.5, abs=0.01)
    assert limited.limited_by is not None and limited.limited_by.startswith("velocity")
    assert limits.violation(limited.drive, FS) is None
    np.testing.assert_allclose(limited.drive, limited.gain * full.drive, rtol=1e-12, atol=1e-15)


def test_tikhonov_and_truncated_svd_against_the_closed_form():
    f = np.linspace(0, 50, 101)
    h = np.zeros((f.size, 2, 2), dtype=complex)
    h[:, 0, 0], h[:, 1, 1] = 2.0, 0.01  # singular values 2 and 0.01
    frf = _fake_frf(f, h)
    lam = 0.05 * 2.0
    tik = regularised_inverse(
        frf, (1.0, 40.0), method="tikhonov", regularisation=0.05, min_coherence=0.0, taper=0.0
    )
    np.testing.assert_allclose(tik.z[50], np.diag([2 / (4 + lam**2), 0.01 / (1e-4 + lam**2)]), rtol=1e-12)
    tsvd = regularised_inverse(
        frf, (1.0, 40.0), method="tsvd", regularisation=0.05, min_coherence=0.0, taper=0.0
    )
    np.testing.assert_allclose(tsvd.z[50], np.diag([0.5, 0.0]), atol=1e-15)
    # outside the band and on low-coherence lines nothing is corrected
    assert np.all(tik.weight[f < 1.0] == 0) and np.all(tik.weight[f > 40.0] == 0)
    low = _fake_frf(f, h, coherence=np.where(f > 20, 0.3, 0.9))
    assert np.all(regularised_inverse(low, (1.0, 40.0), min_coherence=0.6).weight[f > 20] == 0)
    with pytest.raises(InvalidInput, match="band"):
        regularised_inverse(frf, (10.0, 5.0))
    with pytest.raises(InvalidInput, match="method"):
        regularised_inverse(frf, (1.0, 40.0), method="magic")


def _fake_frf(f, h, coherence=None):
    from roadlab_core.iteration.frf import FrfEstimate  # the dataclass, filled by hand for a known H

    coh = np.ones((f.size, 2)) if coherence is None else np.tile(np.asarray(coherence)[:, None], (1, 2))
    eye = np.tile(np.eye(2, dtype=complex), (f.size, 1, 1))
    return FrfEstimate(f, h, coh, eye, h.copy(), np.ones((f.size, 2)), 10, 100, 100.0)


def test_stop_rules_name_what_is_not_met():
    from roadlab_core.iteration import score_channel

    t = np.arange(4000) / FS
    r = np.sin(2 * np.pi * 2 * t) + 0.3 * np.sin(2 * np.pi * 12 * t)
    y = 1.03 * np.sin(2 * np.pi * 2 * t) + 0.2 * np.sin(2 * np.pi * 12 * t)  # the 12 Hz band short by 1/3
    s = score_channel("axle_front_acc", r, y, FS, bands_hz=((1.0, 5.0), (10.0, 15.0)))
    assert StopRules(rms_error=0.2).unmet([s]) == []
    unmet = StopRules(rms_error=0.01, peak_error=0.01, psd_tolerance=0.1, damage_tolerance=0.05).unmet([s])
    assert [u.split(" ")[1] for u in unmet] == ["rms", "peak", "PSD", "damage"]
    assert "PSD ratio 0.444" in unmet[2]  # (0.2 / 0.3)^2
    with pytest.raises(InvalidInput, match="not among the scored slopes"):
        iterate(
            play,
            np.zeros((N, 2)),
            model_inverse(H),
            FS,
            stop=StopRules(damage_tolerance=0.1),
            damage_slopes=(),
        )
