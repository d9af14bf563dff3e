"""Segmented harmonic model: partition of unity, continuity at every seam, exact derivatives, serialisation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from roadlab_core.errors import InvalidInput
from roadlab_core.signal.harmonic_fit import fit_estimated
from roadlab_core.signal.preprocess import preprocess
from roadlab_core.signal.segmented import (
    SegmentedHarmonicModel,
    fit_segmented,
    model_from_dict,
    segment_bounds,
    smoothstep,
)

FS = 256.0


@pytest.fixture(scope="module")
def belgian_lf(shared_data):
    from server.recordings.readers import read_recording

    path = shared_data / "belgian-block-rpc3" / "belgian_block_20kph_pass02.rsp"
    channel = read_recording(path, path.name).channel("WFT1@LF_Z_Acceler.RN_1")
    return preprocess(channel.samples, channel.sample_rate_hz, start_s=0.0, end_s=40.0)


@pytest.fixture(scope="module")
def segmented(belgian_lf):
    return fit_segmented(
        belgian_lf.time_s, belgian_lf.samples, k=72, window_s=10.0, overlap_s=2.0, band_hz=(0.5, 25.0)
    )


def test_smoothstep_is_c3_with_the_right_end_values() -> None:
    u = np.array([-0.5, 0.0, 1.0, 1.5])
    np.testing.assert_array_equal(smoothstep(u), [0, 0, 1, 1])
    for order in (1, 2, 3):
        np.testing.assert_allclose(smoothstep(np.array([1e-12, 1 - 1e-12]), order), 0.0, atol=1e-9)
    # derivatives agree with finite differences of the lower order
    uc = np.linspace(0.05, 0.95, 50)
    for order in range(3):
        fd = (smoothstep(uc + 1e-6, order) - smoothstep(uc - 1e-6, order)) / 2e-6
        np.testing.assert_allclose(fd, smoothstep(uc, order + 1), atol=1e-6 * 60)


def test_segment_bounds_cover_the_record_with_equal_overlaps() -> None:
    b = segment_bounds(3.0, 303.0, 10.0, 2.0)
    assert b[0, 0] == 3.0 and b[-1, 1] == pytest.approx(303.0)
    np.testing.assert_allclose(b[:-1, 1] - b[1:, 0], 2.0)
    assert np.all(b[:, 1] - b[:, 0] <= 10.0 + 1e-9)
    assert len(b) == 38
    np.testing.assert_array_equal(segment_bounds(0.0, 8.0, 10.0, 2.0), [[0.0, 8.0]])
    with pytest.raises(InvalidInput, match="at most half"):
        segment_bounds(0.0, 100.0, 10.0, 6.0)
    with pytest.raises(InvalidInput, match="positive"):
        segment_bounds(0.0, 100.0, 10.0, 0.0)


def test_weights_are_a_partition_of_unity(segmented) -> None:
    model = segmented.model
    t = np.linspace(model.span_s[0] - 1, model.span_s[1] + 1, 20_001)
    for order in range(4):
        total = sum(model.weight(j, t, order) for j in range(model.n_segments))
        np.testing.assert_allclose(total, 1.0 if order == 0 else 0.0, atol=1e-9)


def test_value_and_three_derivatives_are_continuous_at_every_seam(segmented) -> None:
    model = segmented.model
    knots = np.concatenate([model.starts_s[1:], model.ends_s[:-1]])
    eps = 1e-9
    for kind in ("acceleration", "displacement"):
        f = getattr(model, kind)
        for order in range(4):
            scale = np.sqrt(np.mean(f(np.linspace(0, 40, 4001), order) ** 2))
            jump = np.abs(f(knots + eps, order) - f(knots - eps, order))
            assert np.max(jump) < 1e-5 * scale, (kind, order)
    # the check can fail: neighbouring segments alone disagree at the seams by far more than that
    for j, tau in enumerate(model.starts_s[1:]):
        mismatch = abs(model.segments[j].acceleration(tau) - model.segments[j + 1].acceleration(tau))
        assert mismatch > 1e-3 * np.sqrt(
            np.mean(segmented.fits[0].series.acceleration(np.linspace(0, 10, 999)) ** 2)
        )


def test_blended_derivatives_are_exact(segmented) -> None:
    model = segmented.model
    t = np.concatenate([np.linspace(7.5, 10.5, 300), np.linspace(15.0, 17.0, 50)])  # in and out of overlaps
    h = 1e-6
    for kind in ("acceleration", "displacement"):
        f = getattr(model, kind)
        for order in range(3):
            fd = (f(t + h, order) - f(t - h, order)) / (2 * h)
            exact = f(t, order + 1)
            np.testing.assert_allclose(fd, exact, atol=1e-5 * np.max(np.abs(exact)))


def test_displacement_second_derivative_is_the_blend_plus_small_cross_terms(segmented, belgian_lf) -> None:
    model = segmented.model
    t = belgian_lf.time_s
    cross = sum(
        2 * model.weight(j, t, 1) * s.displacement(t, 1) + model.weight(j, t, 2) * s.displacement(t)
        for j, s in enumerate(model.segments)
    )
    np.testing.assert_allclose(model.displacement(t, 2) - model.acceleration(t), cross, atol=1e-9)
    a_rms = np.sqrt(np.mean(model.acceleration(t) ** 2))
    # measured: rms 0.18 %, peak 1.6 % of the acceleration rms (2 s overlaps, 0.5-25 Hz road)
    assert np.sqrt(np.mean(cross**2)) < 0.005 * a_rms
    assert np.max(np.abs(cross)) < 0.03 * a_rms


def test_segmented_beats_one_fit_of_the_whole_record(segmented, belgian_lf) -> None:
    whole = fit_estimated(belgian_lf.time_s, belgian_lf.samples, 72, band_hz=(0.5, 25.0))
    assert segmented.model.n_segments == 5
    assert segmented.r2 > 0.97
    assert segmented.r2 > whole.r2 + 0.1
    # metrics are those of the blended model on every sample
    e = belgian_lf.samples - segmented.model.acceleration(belgian_lf.time_s)
    assert segmented.rmse == pytest.approx(np.sqrt(np.mean(e**2)))


def test_models_round_trip_through_json_exactly(segmented) -> None:
    model = segmented.model
    data = json.loads(json.dumps(model.to_dict()))
    back = model_from_dict(data)
    assert isinstance(back, SegmentedHarmonicModel)
    t = np.linspace(-1, 41, 999)
    for order in range(4):
        np.testing.assert_array_equal(back.displacement(t, order), model.displacement(t, order))
    single = model.segments[0]
    np.testing.assert_array_equal(
        model_from_dict(json.loads(json.dumps(single.to_dict()))).acceleration(t), single.acceleration(t)
    )
    with pytest.raises(InvalidInput):
        model_from_dict({"kind": "segmented", "segments": []})
    with pytest.raises(InvalidInput):
        model_from_dict({"kind": "harmonic", "frequencies_hz": [1.0], "cos": [1.0, 2.0], "sin": [0.0]})
    with pytest.raises(InvalidInput, match="unknown model kind"):
        model_from_dict({"kind": "spline"})


def test_target_r2_per_segment() -> None:
    rng = np.random.default_rng(3)
    t = np.arange(int(30 * FS)) / FS
    y = preprocess(rng.standard_normal(t.size), FS, band_hz=(2.0, 12.0)).samples
    fit = fit_segmented(t, y, k=200, window_s=10.0, overlap_s=2.0, band_hz=(0.5, 25.0), target_r2=0.9)
    assert all(f.r2 >= 0.9 for f in fit.fits)
    assert all(f.k < 200 for f in fit.fits)
    with pytest.raises(InvalidInput, match="estimated"):
        fit_segmented(t, y, k=20, method="fft-bins", target_r2=0.9)
