"""Response scores against their closed forms: TRAC, Sprague-Geers, RMS, PSD and pseudo-damage ratios."""

from __future__ import annotations

import numpy as np
import pytest

from roadlab_core.errors import InvalidInput
from roadlab_core.iteration import (
    damage_ratios,
    psd_band_ratios,
    relative_rms_error,
    rms_ratio,
    score_channel,
    sprague_geers,
    trac,
)

FS = 1000.0
T = np.arange(4000) / FS  # 4 s: whole periods of 2 Hz and 5 Hz


@pytest.fixture
def road() -> np.ndarray:
    rng = np.random.default_rng(0)
    return np.cumsum(rng.standard_normal(T.size)) * 0.01 + np.sin(2 * np.pi * 5 * T)


def test_trac_is_one_for_any_scaled_copy_and_zero_for_sine_against_cosine(road):
    for c in (0.3, 1.0, 2.5, -1.7):
        assert trac(road, c * road) == pytest.approx(1.0, abs=1e-12)
    sine, cosine = np.sin(2 * np.pi * 2 * T), np.cos(2 * np.pi * 2 * T)
    assert trac(sine, cosine) == pytest.approx(0.0, abs=1e-20)
    assert rms_ratio(road, 2.5 * road) == pytest.approx(2.5)


def test_sprague_geers_magnitude_and_phase():
    m = np.sin(2 * np.pi * 2 * T)
    sg = sprague_geers(m, 1.1 * m)
    assert sg.magnitude == pytest.approx(0.10, abs=1e-12)
    assert sg.phase == pytest.approx(0.0, abs=1e-7)
    assert sg.comprehensive == pytest.approx(0.10, abs=1e-7)
    quadrature = sprague_geers(m, np.cos(2 * np.pi * 2 * T))
    assert quadrature.phase == pytest.approx(0.5, abs=1e-12)
    assert quadrature.magnitude == pytest.approx(0.0, abs=1e-12)
    assert sprague_geers(m, -m).phase == pytest.approx(1.0)


def test_relative_rms_psd_and_damage_ratios_of_a_scaled_copy(road):
    assert relative_rms_error(road, 1.1 * road) == pytest.approx(0.1, abs=1e-12)
    bands = ((0.5, 3.0), (3.0, 8.0), (8.0, 50.0))
    for ratio in psd_band_ratios(road, 1.1 * road, FS, bands):
        assert ratio == pytest.approx(1.21, rel=1e-9)
    # ranges scale by c, so D_k by c^k (up to the rainflow class grid: 0.2 % of the span)
    for k, ratio in damage_ratios(road, 1.1 * road, (3.0, 5.0, 8.0)).items():
        assert ratio == pytest.approx(1.1 ** float(k), rel=0.01)


def test_psd_band_ratio_sees_a_missing_band():
    low, high = np.sin(2 * np.pi * 2 * T), 0.5 * np.sin(2 * np.pi * 20 * T)
    r = psd_band_ratios(low + high, low, FS, ((1.0, 5.0), (10.0, 30.0), (100.0, 200.0)))
    assert r[0] == pytest.approx(1.0, rel=1e-6)
    assert r[1] < 1e-6
    assert r[2] is not None  # both have (leakage) power there; the band is scored


def test_score_channel_holds_every_score(road):
    s = score_channel("axle_front_acc", road, 0.9 * road, FS)
    d = s.to_dict()
    assert d["rms_error"] == pytest.approx(0.1)
    assert d["trac"] == pytest.approx(1.0)
    assert d["sprague_geers"]["M"] == pytest.approx(-0.1)
    assert d["damage_ratio"]["5"] == pytest.approx(0.9**5, rel=0.01)
    assert s.peak_error == pytest.approx(-0.1)
    with pytest.raises(InvalidInput, match="one length"):
        relative_rms_error(road, road[:-1])


def test_scored_in_the_corrected_band_content_outside_it_does_not_count():
    # whole periods of 5 Hz (in the 0.5-30 Hz band) and 100 Hz (outside), equal amplitudes
    rate = 1000.0
    t = np.arange(0, 10.0, 1 / rate)
    inside, outside = np.sin(2 * np.pi * 5 * t), np.sin(2 * np.pi * 100 * t)
    s = score_channel("a", inside + outside, inside, rate, slopes=(), band_hz=(0.5, 30.0))
    assert s.rms_error == pytest.approx(0.0, abs=1e-12)
    assert s.rms_ratio == pytest.approx(1.0, rel=1e-12) and s.trac == pytest.approx(1.0, rel=1e-12)
    # whole signal: rms(outside) / rms(inside + outside) = 1 / sqrt(2)
    assert s.rms_error_full_band == pytest.approx(1 / np.sqrt(2), rel=1e-9)
    assert s.to_dict()["scored_band_hz"] == [0.5, 30.0]
    plain = score_channel("a", inside + outside, inside, rate, slopes=())
    assert plain.rms_error == pytest.approx(1 / np.sqrt(2), rel=1e-9) and plain.band_hz is None
