"""Campaign planning to a damage target: repetitions, governing channel, lambda^-k trade-off, behind-plan flag."""

from __future__ import annotations

import math

import pytest

from roadlab_core.errors import InvalidInput
from roadlab_core.fatigue.planning import plan_block, progress, road_target


def test_plan_for_a_distance_of_road() -> None:
    # a 0.5 km recording did (front 10, rear 4); the rig block does (front 2, rear 1) in 60 s
    target = road_target({"front": 10.0, "rear": 4.0}, road_km=0.5, target_km=10.0)
    assert target == {"front": 200.0, "rear": 80.0}
    plan = plan_block(target, {"front": 2.0, "rear": 1.0}, 60.0, k=5.0)
    assert plan.repetitions == 100 and plan.governing_channel == "front"  # 200/2 = 100 > 80/1 = 80
    assert plan.rig_time_s == 6000.0
    assert plan.over_test == {"front": 1.0, "rear": pytest.approx(1.25)}
    table = {row["amplitude_factor"]: row for row in plan.tradeoff}
    assert table[1.0]["repetitions"] == 100
    assert table[1.2]["repetitions"] == math.ceil(100 * 1.2**-5)  # 41: time x lambda^-k
    assert table[0.8]["time_factor"] == pytest.approx(0.8**-5)


def test_amplitude_factors_beyond_the_rig_are_not_offered() -> None:
    plan = plan_block({"a": 10.0}, {"a": 3.0}, 10.0, k=3.0, max_amplitude_factor=1.05)
    assert plan.repetitions == 4  # ceil(3.33)
    assert max(r["amplitude_factor"] for r in plan.tradeoff) == 1.0


def test_progress_flags_a_campaign_behind_plan() -> None:
    target, block = {"front": 200.0, "rear": 80.0}, {"front": 2.0, "rear": 1.0}
    on_plan = progress(target, block, 100, [{"front": 2.0, "rear": 1.0}] * 10)
    assert not on_plan.behind and on_plan.fraction_of_target["front"] == pytest.approx(0.1)
    weak = progress(target, block, 100, [{"front": 1.5, "rear": 1.0}] * 10)  # the rig under-drives the front
    assert weak.behind and weak.behind_channels == ["front"] and weak.ratio["front"] == pytest.approx(0.75)
    assert progress(target, block, 100, []).behind is False


def test_progress_flags_over_testing_above_its_threshold() -> None:
    target, block = {"front": 200.0, "rear": 80.0}, {"front": 2.0, "rear": 1.0}
    hard = progress(target, block, 100, [{"front": 2.0, "rear": 1.6}] * 10)  # rear 1.6x the plan
    assert hard.over_testing and hard.over_channels == ["rear"] and not hard.behind
    assert hard.to_dict()["over_threshold"] == 1.5
    assert not progress(
        target, block, 100, [{"front": 2.0, "rear": 1.6}] * 10, over_threshold=2.0
    ).over_testing
    assert not progress(target, block, 100, []).over_testing
    with pytest.raises(InvalidInput, match="over-testing threshold"):
        progress(target, block, 100, [], over_threshold=1.0)


def test_unreachable_and_bad_targets_are_refused() -> None:
    with pytest.raises(InvalidInput, match="no damage to rear"):
        plan_block({"rear": 1.0}, {"rear": 0.0}, 10.0, k=5.0)
    with pytest.raises(InvalidInput, match="no damage for channel"):
        plan_block({"x": 1.0}, {"front": 1.0}, 10.0, k=5.0)
    with pytest.raises(InvalidInput, match="target distance"):
        road_target({"a": 1.0}, 1.0, -3.0)
