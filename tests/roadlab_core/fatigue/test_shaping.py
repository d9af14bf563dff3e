"""Shaping to the rig's capacity while keeping damage: limits met, untouched content kept, floor refused."""

from __future__ import annotations

import numpy as np
import pytest

from roadlab_core.errors import InvalidInput
from roadlab_core.fatigue.shaping import damage_kept, fit_to_capacity
from roadlab_core.signal.envelope import RigEnvelope

FS = 1000.0
ENV = RigEnvelope(
    max_velocity_m_s=0.199, max_acceleration_m_s2=304.0
)  # the envelope these cases were built on


def _road() -> tuple[np.ndarray, np.ndarray]:
    """A slow 0.8 Hz, 20 mm swell (0.1 m/s) with a 0.5 s burst of 25 Hz, 3 mm (0.47 m/s) at 10 s."""
    t = np.arange(int(20 * FS)) / FS
    slow = 0.02 * np.sin(2 * np.pi * 0.8 * t)
    burst = 0.003 * np.sin(2 * np.pi * 25 * t) * np.exp(-(((t - 10.0) / 0.25) ** 2))
    return t, slow + burst


def _fd_peaks(x: np.ndarray) -> tuple[float, float]:
    v = np.diff(x) * FS  # plain differences, not the implementation's central ones
    return float(np.abs(v).max()), float(np.abs(np.diff(v) * FS).max())


def test_within_capacity_is_unchanged() -> None:
    t = np.arange(int(10 * FS)) / FS
    x = 0.01 * np.sin(2 * np.pi * 1.0 * t)
    fit = fit_to_capacity(x, FS, ENV.max_velocity_m_s, ENV.max_acceleration_m_s2)
    np.testing.assert_array_equal(fit.x_m[:, 0], x)
    c = fit.channels[0]
    assert c.split_hz is None and c.damage_kept == {"3": 1.0, "5": 1.0, "8": 1.0} and c.max_deviation_m == 0.0


def test_only_the_burst_is_attenuated_and_the_limits_hold() -> None:
    t, x = _road()
    fit = fit_to_capacity(x, FS, ENV.max_velocity_m_s, ENV.max_acceleration_m_s2, names=["front"])
    y = fit.x_m[:, 0]
    v, a = _fd_peaks(y)
    assert v <= ENV.max_velocity_m_s * 1.001 and a <= ENV.max_acceleration_m_s2 * 1.001
    far = np.abs(t - 10.0) > 2.0  # away from the burst the road is played at full amplitude
    assert np.abs(y[far] - x[far]).max() < 1e-3 * np.abs(x).max()
    c = fit.channels[0]
    assert c.attenuated_fraction < 0.25 and c.fallback_scale == 1.0
    assert c.damage_kept["5"] > 0.95
    # scaling the whole road to the velocity limit instead keeps scale^k
    assert fit.global_scale_equivalent < 0.5
    assert fit.global_scale_equivalent**5 < 0.05
    assert c.max_deviation_m == pytest.approx(np.abs(y - x).max())
    assert 0 < c.max_deviation_m < 0.004


def test_damage_kept_is_lambda_to_the_k_for_a_scaled_copy() -> None:
    _, x = _road()
    kept = damage_kept(x, 0.3 * x)  # both on the source's class grid: the copy uses 300 of its 1000 classes
    for k, rel in ((3, 1e-2), (5, 2e-2), (8, 4e-2)):
        assert kept[f"{k}"] == pytest.approx(0.3**k, rel=rel)


def test_refuses_below_the_damage_floor_with_the_numbers() -> None:
    t = np.arange(int(10 * FS)) / FS
    x = 0.02 * np.sin(2 * np.pi * 12.0 * t)  # 1.5 m/s everywhere: the rig cannot play any of it
    with pytest.raises(
        InvalidInput, match=r"front keeps .* % of its pseudo-damage at k = 5, below the 50 % floor"
    ):
        fit_to_capacity(
            x, FS, ENV.max_velocity_m_s, ENV.max_acceleration_m_s2, names=["front"], min_damage_kept=0.5
        )
    fit = fit_to_capacity(x, FS, ENV.max_velocity_m_s, ENV.max_acceleration_m_s2)
    assert _fd_peaks(fit.x_m[:, 0])[0] <= ENV.max_velocity_m_s * 1.001


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(x_m=np.zeros(5)), "N >= 16"),
        (dict(x_m=np.r_[np.zeros(20), np.nan]), "non-finite"),
        (dict(rate_hz=0.0), "rate_hz"),
        (dict(min_damage_kept=1.5), "floor"),
        (dict(names=["a", "b"]), "names"),
    ],
)
def test_bad_input(kwargs: dict, match: str) -> None:
    args = dict(x_m=np.sin(np.arange(100.0)), rate_hz=FS, max_velocity_m_s=0.2, max_acceleration_m_s2=300.0)
    args.update(kwargs)
    with pytest.raises(InvalidInput, match=match):
        fit_to_capacity(**args)
