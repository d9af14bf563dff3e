"""Campaigns planned to a damage target, and progress against it.

Target: "equivalent to D km of this road". A recording of L km of the road does the road
damage d_road[c] to channel c (pseudo-damage, slope k); the target is t[c] = (D / L) d_road[c].
One rig block (a reference, or a run of it) does b[c]. Repetitions n = ceil(max_c t[c] / b[c]);
the channel where that maximum is reached governs (the others are over-tested by
n b[c] / t[c]). Rig time = n x block duration.

Amplitude factor / time trade-off: playing the block at lambda times its amplitude multiplies
every range by lambda and its damage by lambda^k, so the repetitions and the rig time scale by
lambda^-k (lambda = 1.1 at k = 5 saves 38 %; lambda = 0.9 costs 69 %). lambda > 1 only as far as
the rig's capacity allows (`max_amplitude_factor`, from the reference's use of its limits).

Progress: damage accumulated per channel from completed repetitions (measured on the rig when
available) against the plan's damage for the repetitions done; a ratio below `behind_threshold`
(default 0.9) flags the campaign as behind its plan; a ratio above `over_threshold` (default 1.5)
flags it as over-testing (the rig does much more damage than planned: the plan's rig time and
repetitions overstate what the target needs, and the part is loaded harder than the road would).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from roadlab_core.errors import InvalidInput

DEFAULT_BEHIND_THRESHOLD = 0.9  # accumulated / planned damage below this is "behind plan" [1]
DEFAULT_OVER_THRESHOLD = 1.5  # accumulated / planned damage above this is "over-testing" [1]
DEFAULT_FACTORS: tuple[float, ...] = (0.8, 0.9, 1.0, 1.1, 1.2)  # amplitude factors tabled [1]


@dataclass(frozen=True)
class Plan:
    """A plan for one block: `repetitions` of a block of `block_duration_s` reach `target` on every channel."""

    target: dict[str, float]  # channel -> target pseudo-damage
    block_damage: dict[str, float]  # channel -> pseudo-damage of one block
    repetitions: int
    governing_channel: str
    block_duration_s: float
    rig_time_s: float
    over_test: dict[str, float]  # channel -> n b / t (>= 1; 1 on the governing channel)
    k: float
    tradeoff: list[dict[str, float]] = field(default_factory=list)  # amplitude factor -> reps, time
    distance_km: float | None = None
    road_km: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "k": self.k,
            "target": self.target,
            "target_distance_km": self.distance_km,
            "road_distance_km": self.road_km,
            "block_damage": self.block_damage,
            "repetitions": self.repetitions,
            "governing_channel": self.governing_channel,
            "block_duration_s": self.block_duration_s,
            "rig_time_s": self.rig_time_s,
            "rig_time_h": self.rig_time_s / 3600.0,
            "over_test": self.over_test,
            "amplitude_tradeoff": self.tradeoff,
            "rule": "repetitions = ceil(max_c target_c / block_c); rig time x lambda^-k at amplitude factor lambda",
        }


def _positive(name: str, v: float) -> float:
    if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
        raise InvalidInput(f"{name} must be a positive number, got {v!r}")
    return float(v)


def road_target(road_damage: Mapping[str, float], road_km: float, target_km: float) -> dict[str, float]:
    """Target damage per channel for `target_km` of a road whose recording of `road_km` did `road_damage`."""
    _positive("the recording's distance (km)", road_km)
    _positive("the target distance (km)", target_km)
    return {c: float(d) * target_km / road_km for c, d in road_damage.items()}


def plan_block(
    target: Mapping[str, float],
    block_damage: Mapping[str, float],
    block_duration_s: float,
    k: float,
    *,
    max_amplitude_factor: float | None = None,
    factors: Sequence[float] = DEFAULT_FACTORS,
    distance_km: float | None = None,
    road_km: float | None = None,
) -> Plan:
    """Repetitions, governing channel and rig time for one block to reach `target` (same channels, same k)."""
    _positive("block duration (s)", block_duration_s)
    _positive("slope k", k)
    if not target:
        raise InvalidInput("the target names no channel")
    missing = [c for c in target if c not in block_damage]
    if missing:
        raise InvalidInput(f"the block has no damage for channel(s) {', '.join(missing)}")
    ratios = {}
    for c, t in target.items():
        b = float(block_damage[c])
        if t < 0 or not math.isfinite(t):
            raise InvalidInput(f"target damage of {c} must be >= 0, got {t!r}")
        if t > 0 and b <= 0:
            raise InvalidInput(
                f"the block does no damage to {c}: no number of repetitions reaches its target"
            )
        ratios[c] = t / b if t > 0 else 0.0
    governing = max(ratios, key=lambda c: ratios[c])
    need = ratios[governing]
    reps = max(1, math.ceil(need - 1e-9))
    over = {c: (reps * float(block_damage[c]) / t if t > 0 else math.inf) for c, t in target.items()}
    tradeoff = []
    for lam in factors:
        _positive("amplitude factor", lam)
        if max_amplitude_factor is not None and lam > max_amplitude_factor:
            continue
        r = max(1, math.ceil(need * lam**-k - 1e-9))
        tradeoff.append(
            {
                "amplitude_factor": float(lam),
                "repetitions": r,
                "rig_time_s": r * block_duration_s,
                "time_factor": lam**-k,
            }  # fmt: skip
        )
    return Plan(
        target={c: float(v) for c, v in target.items()},
        block_damage={c: float(block_damage[c]) for c in target},
        repetitions=reps,
        governing_channel=governing,
        block_duration_s=float(block_duration_s),
        rig_time_s=reps * float(block_duration_s),
        over_test={c: (v if math.isfinite(v) else -1.0) for c, v in over.items()},
        k=float(k),
        tradeoff=tradeoff,
        distance_km=distance_km,
        road_km=road_km,
    )


@dataclass(frozen=True)
class Progress:
    """Damage accumulated against the plan."""

    repetitions_done: int
    repetitions_planned: int
    accumulated: dict[str, float]  # channel -> damage done so far
    planned_so_far: dict[str, float]  # channel -> plan's damage for the repetitions done
    ratio: dict[str, float]  # accumulated / planned_so_far
    fraction_of_target: dict[str, float]
    behind: bool
    behind_channels: list[str]
    threshold: float
    over_testing: bool = False
    over_channels: list[str] = field(default_factory=list)
    over_threshold: float = DEFAULT_OVER_THRESHOLD

    def to_dict(self) -> dict[str, Any]:
        return {
            "repetitions_done": self.repetitions_done,
            "repetitions_planned": self.repetitions_planned,
            "accumulated": self.accumulated,
            "planned_so_far": self.planned_so_far,
            "ratio_to_plan": self.ratio,
            "fraction_of_target": self.fraction_of_target,
            "behind_plan": self.behind,
            "behind_channels": self.behind_channels,
            "behind_threshold": self.threshold,
            "over_testing": self.over_testing,
            "over_channels": self.over_channels,
            "over_threshold": self.over_threshold,
        }


def progress(
    plan_target: Mapping[str, float],
    planned_block: Mapping[str, float],
    repetitions_planned: int,
    done: Sequence[Mapping[str, float]],
    threshold: float = DEFAULT_BEHIND_THRESHOLD,
    over_threshold: float = DEFAULT_OVER_THRESHOLD,
) -> Progress:
    """Accumulate `done` (one damage mapping per completed repetition, as measured) against the plan."""
    if not (0 < threshold <= 1):
        raise InvalidInput(f"the behind-plan threshold must be in (0, 1], got {threshold!r}")
    if not (isinstance(over_threshold, int | float) and math.isfinite(over_threshold) and over_threshold > 1):
        raise InvalidInput(f"the over-testing threshold must be a number > 1, got {over_threshold!r}")
    acc = {c: 0.0 for c in plan_target}
    for rep in done:
        for c in acc:
            acc[c] += float(rep.get(c, 0.0))
    n = len(done)
    planned = {c: n * float(planned_block.get(c, 0.0)) for c in plan_target}
    ratio = {c: (acc[c] / planned[c] if planned[c] > 0 else 1.0) for c in plan_target}
    frac = {c: (acc[c] / t if t > 0 else 1.0) for c, t in plan_target.items()}
    behind = sorted(c for c, r in ratio.items() if n > 0 and r < threshold)
    over = sorted(c for c, r in ratio.items() if n > 0 and planned[c] > 0 and r > over_threshold)
    return Progress(
        n, int(repetitions_planned), acc, planned, ratio, frac, bool(behind), behind, float(threshold),
        bool(over), over, float(over_threshold),
    )  # fmt: skip
