"""Reference shaping with the damage options: the floor in both modes, fatigue editing of a reference."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from roadlab_core.errors import InvalidInput
from roadlab_core.fatigue import channel_damage
from roadlab_core.fatigue.damage_options import DamageOptions, shape_for_damage
from roadlab_core.signal.envelope import RigEnvelope
from roadlab_core.signal.reference import ShapingOptions, channel_pair, shape_reference
from roadlab_core.signal.sampled_displacement import SampledDisplacement

ENV = RigEnvelope(max_velocity_m_s=0.199, max_acceleration_m_s2=304.0)
SCALE_ALL = ShapingOptions(scale_to_fit=True, scale_to_velocity=True, scale_to_acceleration=True, fade_s=0.5)
RATE = 200.0


def _road() -> tuple:
    """24 s: a 1 mm 0.7 Hz swell, with 6 mm 3 Hz cobbles from 6-10 s and 15-19 s (0.11 m/s, within the rig)."""
    t = np.arange(int(24 * RATE)) / RATE
    x = 0.001 * np.sin(2 * np.pi * 0.7 * t)
    for start in (6.0, 15.0):
        on = (t > start) & (t < start + 4.0)
        x = x + np.where(
            on, 0.006 * np.sin(2 * np.pi * 3.0 * t) * np.sin(np.pi * (t - start) / 4.0) ** 2, 0.0
        )
    return channel_pair(SampledDisplacement(t, x), SampledDisplacement(t, 0.8 * x))


def test_editing_shortens_the_reference_and_keeps_the_damage_of_the_road() -> None:
    res = shape_for_damage(*_road(), ENV, SCALE_ALL, DamageOptions(edit_keep=0.95), rate_hz=RATE)
    ed = res.report["editing"]
    assert ed["time_saved_pct"] > 30.0 and res.reference.duration_s < 0.7 * res.report["road_duration_s"]
    assert res.t_s is not None and res.x_m is not None and res.x_m.shape == (res.t_s.size, 2)
    # independent count: the final reference against the unedited one (scale 1: the road fits the rig)
    road = shape_reference(*_road(), ENV, SCALE_ALL)
    assert road.scale == 1.0
    q_road = road.sample(RATE).x_m - ENV.mid_stroke_m
    q_ref = res.reference.sample(RATE).x_m - ENV.mid_stroke_m
    for i, act in enumerate(("front", "rear")):
        mine = (
            channel_damage(q_ref[:, i]).pseudo_damage["5"] / channel_damage(q_road[:, i]).pseudo_damage["5"]
        )
        assert mine > 0.93 and res.report["damage_kept"][act]["5"] == pytest.approx(mine, rel=0.03)
    assert res.report["counted"] is True and res.report["worst_damage_kept"]["5"] >= 0.93
    # the edited reference passes the rig's checks like any other
    usage = res.reference.usage
    assert usage is not None and max(usage.velocity_pct, usage.acceleration_pct, usage.excursion_pct) <= 100.0


def test_the_floor_refuses_global_scaling_that_throws_the_damage_away() -> None:
    fast = ShapingOptions(scale=3.0, scale_to_fit=True, scale_to_velocity=True, scale_to_acceleration=True)
    scaled = shape_for_damage(*_road(), ENV, fast, rate_hz=RATE)
    lam = scaled.reference.scale / 3.0
    assert lam < 1 and scaled.report["damage_kept"]["front"]["5"] == pytest.approx(lam**5)
    assert scaled.t_s is None and scaled.report["counted"] is False
    with pytest.raises(
        InvalidInput, match=r"front actuator keeps .* below the 90 % floor .* try mode keep_damage"
    ):
        shape_for_damage(*_road(), ENV, fast, DamageOptions(min_damage_kept=0.9), rate_hz=RATE)
    # keep-damage mode: refused below the floor too, with what global scaling would have kept
    with pytest.raises(
        InvalidInput, match=r"keeps .* below the 90 % floor .*; scaling the whole reference would keep"
    ):
        shape_for_damage(*_road(), ENV, replace(fast, scale_to_velocity=False),
                         DamageOptions(mode="keep_damage", min_damage_kept=0.9), rate_hz=RATE)  # fmt: skip


@pytest.mark.parametrize(
    ("kw", "match"),
    [({"mode": "all"}, "mode must be"), ({"min_damage_kept": 0.0}, "min_damage_kept"),
     ({"edit_keep": 0.3}, "edit_keep"), ({"edit_window_s": -1.0}, "edit_window_s")],
)  # fmt: skip
def test_bad_options_are_refused(kw: dict, match: str) -> None:
    with pytest.raises(InvalidInput, match=match):
        DamageOptions(**kw)


def test_keep_damage_and_editing_together_stay_within_the_rig() -> None:
    fast = ShapingOptions(scale=3.0, scale_to_fit=True, fade_s=0.5)  # the cobbles x 3 are too fast
    res = shape_for_damage(
        *_road(), ENV, fast, DamageOptions(mode="keep_damage", edit_keep=0.95), rate_hz=RATE
    )
    ed = res.report["editing"]
    assert ed["reshape_mode"] == "keep_damage" and ed["time_saved_pct"] > 30.0
    s = res.reference.sample(RATE)
    assert (
        np.abs(s.v_m_s).max() <= ENV.max_velocity_m_s and np.abs(s.a_m_s2).max() <= ENV.max_acceleration_m_s2
    )
    # counted against the road at scale 3 (the editing's loss included), global scaling reported beside it
    glob = res.report["global_scaling"]["damage_kept"]["5"]
    assert 0 < res.report["worst_damage_kept"]["5"] <= 1.0 and glob < 1.0


def test_a_scale_far_beyond_the_rig_is_refused_not_counted_to_nan() -> None:
    huge = ShapingOptions(scale=1e12, scale_to_fit=True, scale_to_velocity=True, scale_to_acceleration=True)
    with pytest.raises(InvalidInput, match="times what the rig allows"):
        shape_for_damage(*_road(), ENV, huge, DamageOptions(edit_keep=0.95), rate_hz=RATE)
    with pytest.raises(InvalidInput):  # keep_damage: refused too (by the count or by the scale check)
        shape_for_damage(*_road(), ENV, replace(huge, scale_to_velocity=False, scale_to_acceleration=False),
                         DamageOptions(mode="keep_damage"), rate_hz=RATE)  # fmt: skip
