"""References that keep the damage: the shaped reference passes the rig checks and keeps more than scaling."""

from __future__ import annotations

import numpy as np
import pytest

from roadlab_core.errors import InvalidInput
from roadlab_core.fatigue import channel_damage
from roadlab_core.fatigue.reference_damage import reference_damage, scaled_damage_kept, shape_keeping_damage
from roadlab_core.signal.envelope import RigEnvelope
from roadlab_core.signal.harmonic import HarmonicSeries
from roadlab_core.signal.reference import ShapingOptions, delayed_pair, shape_reference

ENV = RigEnvelope(
    max_velocity_m_s=0.199, max_acceleration_m_s2=304.0
)  # the envelope these cases were built on
SCALE_ALL = ShapingOptions(scale_to_fit=True, scale_to_velocity=True, scale_to_acceleration=True)


def _road() -> tuple:
    """Acceleration harmonics: a 1.1 Hz swell (25 mm) plus 14 and 19 Hz cobbles that need ~0.5 m/s."""
    f = np.array([1.1, 14.0, 19.0])
    amp_x = np.array([0.025, 0.004, 0.0025])  # displacement amplitudes [m]
    acc = amp_x * (2 * np.pi * f) ** 2
    series = HarmonicSeries(f, acc, np.zeros(3))
    return delayed_pair(series, 0.2, (0.0, 12.0))


def test_scaled_reference_keeps_scale_to_the_k_by_counting_too() -> None:
    ref = shape_reference(*_road(), ENV, SCALE_ALL)
    assert ref.scale < 0.5
    kept = scaled_damage_kept(ref.scale)
    d = reference_damage(ref.sample(1000.0), ENV.mid_stroke_m)
    from dataclasses import replace

    d1 = reference_damage(replace(ref, scale=1.0, usage=None).sample(1000.0), ENV.mid_stroke_m)
    for k in ("3", "5", "8"):
        counted = (
            d["front"]["displacement_m"]["pseudo_damage"][k]
            / d1["front"]["displacement_m"]["pseudo_damage"][k]
        )
        assert counted == pytest.approx(kept[k], rel=2e-2)


def test_keep_damage_reference_passes_the_checks_and_keeps_far_more() -> None:
    res = shape_keeping_damage(*_road(), ENV, ShapingOptions())
    usage = res.reference.usage
    assert usage is not None and usage.velocity_pct <= 100.0 and usage.acceleration_pct <= 100.0
    samples = res.reference.sample(1000.0)
    assert np.abs(samples.v_m_s).max() <= ENV.max_velocity_m_s
    glob = scaled_damage_kept(res.global_scale)
    for act in ("front", "rear"):
        for k in ("3", "5", "8"):
            assert res.damage_kept[act][k] > 5 * glob[k]
        assert (
            res.damage_kept[act]["5"] > 0.3
        )  # the swell is kept at full amplitude (cobbles on it widened its ranges)
    # independent count of the final reference against the road at scale 1
    from dataclasses import replace

    road = shape_reference(*_road(), ENV, SCALE_ALL)
    road1 = replace(road, scale=1.0, usage=None).sample(1000.0).x_m[:, 0] - ENV.mid_stroke_m
    n = min(road1.size, samples.t_s.size)
    mine = channel_damage(samples.x_m[:n, 0] - ENV.mid_stroke_m).pseudo_damage["5"]
    assert mine / channel_damage(road1[:n]).pseudo_damage["5"] == pytest.approx(
        res.damage_kept["front"]["5"], rel=0.03
    )
    rep = res.report()
    assert rep["global_scaling"]["scale"] == pytest.approx(road.scale)
    assert rep["max_deviation_m"]["front"] > 0


def test_keep_damage_refuses_below_the_floor() -> None:
    with pytest.raises(InvalidInput, match=r"keeps .* below the 99 % floor"):
        shape_keeping_damage(*_road(), ENV, ShapingOptions(), min_damage_kept=0.99)


def test_a_road_within_capacity_comes_back_unchanged() -> None:
    f = np.array([0.9, 2.3])
    amp_x = np.array([0.01, 0.003])  # 0.06 m/s: well within the rig
    series = HarmonicSeries(f, amp_x * (2 * np.pi * f) ** 2, np.zeros(2))
    res = shape_keeping_damage(*delayed_pair(series, 0.2, (0.0, 10.0)), ENV, ShapingOptions())
    for act in ("front", "rear"):
        assert min(res.damage_kept[act].values()) > 0.999
        assert res.max_deviation_m[act] < 5e-4  # the faded samples' mean is removed again: a 0.2 mm offset
    assert all(c.split_hz is None for c in res.capacity.channels)
