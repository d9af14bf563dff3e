"""Preprocessing: filter response, zero phase, exact replay of recorded steps, clipping, bad parameters."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import signal as sps

from roadlab_core.errors import InvalidInput
from roadlab_core.signal.preprocess import (
    PreprocessStep,
    apply_steps,
    bandpass,
    detect_clipping,
    preprocess,
)

FS = 256.0


def _tones(t: np.ndarray, *pairs: tuple[float, float]) -> np.ndarray:
    return sum(a * np.sin(2 * np.pi * f * t + 0.3 * f) for f, a in pairs)


def test_bandpass_keeps_passband_with_zero_phase_and_removes_out_of_band() -> None:
    t = np.arange(int(60 * FS)) / FS
    inband = _tones(t, (5.0, 1.0), (12.0, 0.5))
    x = inband + 3.0 * np.sin(2 * np.pi * 0.05 * t) + 2.0 * np.sin(2 * np.pi * 60.0 * t)
    y = bandpass(x, FS, 0.5, 25.0, order=4)
    core = slice(int(10 * FS), int(50 * FS))  # away from the ends
    # zero phase: the in-band tones come back in place (no delay), at the -0.0x dB passband gain
    np.testing.assert_allclose(y[core], inband[core], atol=0.02)
    # out of band: 60 Hz and 0.05 Hz attenuated by far more than 40 dB
    residual = y[core] - inband[core]
    assert np.sqrt(np.mean(residual**2)) < 0.01


def test_bandpass_matches_independent_design() -> None:
    rng = np.random.default_rng(1)
    x = rng.standard_normal(4096)
    sos = sps.butter(4, [0.5, 25.0], btype="bandpass", fs=FS, output="sos")
    np.testing.assert_allclose(bandpass(x, FS, 0.5, 25.0), sps.sosfiltfilt(sos, x), rtol=0, atol=1e-12)


def test_steps_replay_exactly_and_survive_json() -> None:
    rng = np.random.default_rng(2)
    raw = rng.standard_normal(int(40 * FS)) + 0.01 * np.arange(int(40 * FS))
    pre = preprocess(raw, FS, band_hz=(0.5, 25.0), resample_hz=200.0, start_s=5.0, end_s=25.0)
    assert [s.name for s in pre.steps] == [
        "detect_clipping",
        "detrend",
        "bandpass",
        "resample",
        "window",
        "detrend",
    ]
    assert pre.sample_rate_hz == 200.0
    assert pre.t0_s == pytest.approx(5.0)
    assert pre.n == 4000
    assert abs(pre.samples.mean()) < 1e-12
    stored = json.loads(json.dumps(pre.steps_as_dicts()))
    again = apply_steps(raw, FS, stored)
    np.testing.assert_array_equal(again.samples, pre.samples)
    assert again.t0_s == pre.t0_s and again.sample_rate_hz == pre.sample_rate_hz
    np.testing.assert_allclose(pre.time_s[:2], [5.0, 5.005])


def test_window_is_cut_after_filtering_the_whole_record() -> None:
    t = np.arange(int(30 * FS)) / FS
    x = np.sin(2 * np.pi * 3.0 * t)
    pre = preprocess(x, FS, start_s=10.0, end_s=20.0, detrend=None)
    # no filter edge transient at the window start: the window is the middle of a filtered record
    np.testing.assert_allclose(pre.samples, np.sin(2 * np.pi * 3.0 * pre.time_s), atol=2e-3)


def test_clipping_detection_counts_runs_at_the_extremes() -> None:
    rng = np.random.default_rng(3)
    x = rng.standard_normal(10_000)
    assert not detect_clipping(x).suspected
    clipped = np.clip(x * 3, -2.5, 2.5)
    report = detect_clipping(clipped, min_run=3)
    assert report.suspected
    # an oracle: count runs >= 3 by a plain loop
    runs = 0
    for level in (2.5, -2.5):
        length = 0
        for v in list(clipped) + [0.0]:
            if v == level:
                length += 1
            else:
                runs += length >= 3
                length = 0
    assert report.runs == runs
    pre = preprocess(clipped, FS)
    assert pre.clipping is not None and pre.clipping.runs == runs


@pytest.mark.parametrize(
    ("kwargs", "reason"),
    [
        ({"band_hz": (0.5, 128.0)}, "Nyquist"),
        ({"band_hz": (0.0, 25.0)}, "0 < low < high"),
        ({"band_hz": (30.0, 25.0)}, "0 < low < high"),
        ({"start_s": 5.0, "end_s": 50.0}, "outside the record"),
        ({"start_s": -1.0, "end_s": 5.0}, "outside the record"),
        ({"start_s": 8.0, "end_s": 6.0}, "must be after"),
        ({"start_s": 0.0, "end_s": 3.0}, "too short"),
        ({"resample_hz": -5.0}, "positive"),
        ({"detrend": "cubic"}, "detrend type"),
    ],
)
def test_bad_parameters_raise_bad_input_with_reason(kwargs: dict, reason: str) -> None:
    x = np.random.default_rng(4).standard_normal(int(20 * FS))
    with pytest.raises(InvalidInput, match=reason):
        preprocess(x, FS, **kwargs)


def test_bad_samples_and_unknown_steps() -> None:
    with pytest.raises(InvalidInput, match="non-finite"):
        preprocess(np.array([0.0, np.nan, 1.0] * 1000), FS)
    with pytest.raises(InvalidInput, match="positive"):
        preprocess(np.zeros(1000), 0.0)
    with pytest.raises(InvalidInput, match="unknown preprocessing step"):
        apply_steps(np.zeros(1000), FS, [{"name": "magic", "params": {}}])
    with pytest.raises(InvalidInput, match="too short for the band-pass"):
        apply_steps(np.zeros(10), FS, [PreprocessStep("bandpass", {"low_hz": 1.0, "high_hz": 20.0})])
