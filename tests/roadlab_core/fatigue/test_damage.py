"""Pseudo-damage per slope, damage-equivalent range and the fatigue damage spectrum (against closed forms)."""

from __future__ import annotations

import numpy as np
import pytest

from roadlab_core.errors import InvalidInput
from roadlab_core.fatigue import (
    channel_damage,
    damage_equivalent_range,
    fatigue_damage_spectrum,
    sine_fds_closed_form,
)
from roadlab_core.fatigue.fds import sdof_response


def test_sine_pseudo_damage_is_cycles_times_range_to_the_k() -> None:
    fs, f, amp, n_cycles = 1000.0, 5.0, 0.02, 50
    t = np.arange(int(n_cycles / f * fs) + 1) / fs
    d = channel_damage(amp * np.sin(2 * np.pi * f * t), sample_rate_hz=fs)
    assert d.count.cycles == pytest.approx(n_cycles, abs=0.51)
    for k in (3, 5, 8):
        assert d.pseudo_damage[f"{k}"] == pytest.approx(n_cycles * (2 * amp) ** k, rel=0.02)
        # 50 cycles of range 2 amp are the damage-equivalent range at n_eq = 50
        assert damage_equivalent_range(d.pseudo_damage[f"{k}"], k, n_eq=n_cycles) == pytest.approx(
            2 * amp, rel=0.01
        )
    out = d.to_dict()
    assert set(out["pseudo_damage"]) == {"3", "5", "8"} and out["duration_s"] == pytest.approx(10.0)
    assert "range" in out["settings"]["damage"]


def test_scaling_by_lambda_scales_damage_by_lambda_to_the_k() -> None:
    rng = np.random.default_rng(5)
    x = np.cumsum(rng.normal(size=5000))
    d1 = channel_damage(x)
    d2 = channel_damage(0.19 * x)
    for k in (3, 5, 8):
        assert d2.pseudo_damage[f"{k}"] / d1.pseudo_damage[f"{k}"] == pytest.approx(0.19**k, rel=1e-9)


def test_sdof_response_matches_the_frequency_response() -> None:
    fs, f, fn, q = 2000.0, 12.0, 15.0, 10.0
    t = np.arange(int(20 * fs)) / fs
    z = sdof_response(np.sin(2 * np.pi * f * t), fs, fn, q)
    w, r = 2 * np.pi * fn, f / fn
    expected = 1.0 / (w * w * np.sqrt((1 - r * r) ** 2 + (r / q) ** 2))
    assert np.abs(z[-int(fs) :]).max() == pytest.approx(expected, rel=2e-3)


def test_fds_of_a_sine_against_its_closed_form() -> None:
    fs, f, amp, duration = 1000.0, 10.0, 5.0, 100.0
    t = np.arange(int(duration * fs)) / fs
    ramp = np.clip(t / 5.0, 0, 1)  # a slow start keeps the free-vibration transient out of the count
    ramp = ramp * ramp * (3 - 2 * ramp)
    x = amp * ramp * np.sin(2 * np.pi * f * t)
    fn = np.array([5.0, 8.0, 10.0, 12.0, 20.0, 50.0, 100.0])
    fds = fatigue_damage_spectrum(x, fs, fn, q=10.0)
    for k in (3, 5, 8):
        # steady part: (duration - ramp) full cycles plus the ramp's share
        closed = sine_fds_closed_form(amp, f, duration - 2.5, fn, 10.0, k)
        np.testing.assert_allclose(fds.damage[f"{k}"], closed, rtol=0.03)
    assert fds.damage["5"].argmax() == 2  # the oscillator at the sine's frequency is damaged most


def test_fds_refuses_a_natural_frequency_above_a_quarter_of_the_rate() -> None:
    with pytest.raises(InvalidInput, match="natural frequency"):
        fatigue_damage_spectrum(np.sin(np.arange(1000.0)), 100.0, [30.0])
    with pytest.raises(InvalidInput, match="slope"):
        channel_damage([0.0, 1.0, 0.0], slopes=[0.5])


def test_overflowing_loads_are_refused_with_the_reason() -> None:
    with pytest.raises(InvalidInput, match="overflows float64"):
        channel_damage([0.0, 1e300, -1e300, 1e300])
    with pytest.raises(InvalidInput, match="span"):
        channel_damage([0.0, 1e308, -1e308])
