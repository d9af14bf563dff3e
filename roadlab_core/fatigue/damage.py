"""Pseudo-damage, Miner damage on a Woehler (S-N) curve, and the damage-equivalent load.

Pseudo-damage is what a durability lab compares signals by when the component's S-N curve
is unknown: D_k = sum_i n_i * S_i^k with S_i the cycle RANGE in the channel's SI unit and
the curve's constant C = 1 (so D_k has the unit [unit^k]; only ratios between signals of the
same channel mean something). The slope k is uncertain (welded steel about 3, notched or
machined parts 5, rubber and smooth parts 8 and more), so RoadLab reports a band, k = 3, 5, 8.
An amplitude-based curve (S_a = S / 2) divides D_k by 2^k; ratios are unchanged.

Miner damage on a real curve (`Woehler`): N(S) = N_D (S / S_D)^-k above the knee S_D;
below it "elementary" Miner keeps the slope k, Haibach uses 2k - 1, "original" Miner counts
nothing. D = sum n_i / N(S_i).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from roadlab_core.errors import InvalidInput
from roadlab_core.fatigue.rainflow import CountSettings, RainflowCount, count_cycles

DEFAULT_SLOPES: tuple[float, ...] = (3.0, 5.0, 8.0)  # Basquin slopes reported together [1]
DEFAULT_N_EQ = 1.0e6  # cycles of the damage-equivalent load [1]
Basis = Literal["range", "amplitude"]
MinerRule = Literal["elementary", "haibach", "original"]


def check_slopes(slopes: Iterable[float]) -> tuple[float, ...]:
    ks = tuple(float(k) for k in slopes)
    if not ks:
        raise InvalidInput("give at least one slope k")
    for k in ks:
        if not (math.isfinite(k) and 1.0 <= k <= 30.0):
            raise InvalidInput(f"slope k must be between 1 and 30, got {k:g}")
    return ks


def k_key(k: float) -> str:
    """JSON key of a slope: "5" for 5.0, "3.5" for 3.5."""
    return f"{k:g}"


def _ranges(ranges: ArrayLike, counts: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    s = np.asarray(ranges, dtype=np.float64)
    n = np.asarray(counts, dtype=np.float64)
    if s.shape != n.shape or s.ndim != 1:
        raise InvalidInput(
            f"ranges and counts must be (M,) arrays of one length, got {s.shape} and {n.shape}"
        )
    if np.any(s < 0) or np.any(n < 0) or not (np.all(np.isfinite(s)) and np.all(np.isfinite(n))):
        raise InvalidInput("ranges and counts must be finite and >= 0")
    return s, n


def pseudo_damage(ranges: ArrayLike, counts: ArrayLike, k: float, basis: Basis = "range") -> float:
    """sum n_i * S_i^k (C = 1); S_i the range, or the amplitude (range / 2) with ``basis="amplitude"``."""
    s, n = _ranges(ranges, counts)
    if basis == "amplitude":
        s = s / 2.0
    elif basis != "range":
        raise InvalidInput(f"basis must be 'range' or 'amplitude', got {basis!r}")
    return float(np.sum(n * s ** float(k)))


def damage_equivalent_range(damage: float, k: float, n_eq: float = DEFAULT_N_EQ) -> float:
    """Range S_eq that does `damage` (= sum n S^k, C = 1) in `n_eq` constant-range cycles: (D / n_eq)^(1/k)."""
    if not (n_eq > 0 and math.isfinite(n_eq)):
        raise InvalidInput(f"n_eq must be a positive number of cycles, got {n_eq!r}")
    return float((damage / n_eq) ** (1.0 / k))


@dataclass(frozen=True)
class Woehler:
    """An S-N curve: N_D cycles at S_D (the knee), slope k above it; `basis` says whether S is range or amplitude."""

    s_d: float
    n_d: float
    k: float
    basis: Basis = "amplitude"

    def __post_init__(self) -> None:
        if not (self.s_d > 0 and self.n_d > 0 and math.isfinite(self.s_d) and math.isfinite(self.n_d)):
            raise InvalidInput(
                f"Woehler knee must be positive and finite, got S_D={self.s_d!r}, N_D={self.n_d!r}"
            )
        check_slopes([self.k])


def miner_damage(
    ranges: ArrayLike, counts: ArrayLike, curve: Woehler, rule: MinerRule = "elementary"
) -> float:
    """Palmgren-Miner damage sum n_i / N(S_i) of cycles with the given RANGES on `curve`."""
    s, n = _ranges(ranges, counts)
    if curve.basis == "amplitude":
        s = s / 2.0
    x = s / curve.s_d
    above = x >= 1.0
    d = np.zeros_like(s)
    d[above] = n[above] * x[above] ** curve.k / curve.n_d
    if rule == "elementary":
        d[~above] = n[~above] * x[~above] ** curve.k / curve.n_d
    elif rule == "haibach":
        d[~above] = n[~above] * x[~above] ** (2.0 * curve.k - 1.0) / curve.n_d
    elif rule != "original":
        raise InvalidInput(f"Miner rule must be elementary, haibach or original, got {rule!r}")
    return float(d.sum())


@dataclass(frozen=True)
class ChannelDamage:
    """Damage of one channel: the count and the pseudo-damage per slope (range-based, C = 1)."""

    count: RainflowCount
    slopes: tuple[float, ...]
    pseudo_damage: dict[str, float]  # k_key(k) -> sum n S^k, [unit^k]
    equivalent_range: dict[str, float]  # k_key(k) -> S_eq at n_eq cycles, [unit]
    n_eq: float
    duration_s: float | None = None

    def to_dict(self) -> dict[str, Any]:
        c = self.count
        return {
            "cycles": c.cycles,
            "pseudo_damage": dict(self.pseudo_damage),
            "damage_equivalent_range": dict(self.equivalent_range),
            "n_eq": self.n_eq,
            "max_range": float(c.ranges.max()) if c.ranges.size else 0.0,
            "residue_points": int(c.residue.size),
            "duration_s": self.duration_s,
            "settings": {
                **c.settings_dict(),
                "slopes": list(self.slopes),
                "damage": "sum n_i * S_i^k, S_i the cycle range in the channel's SI unit, C = 1 (Miner elementary)",
            },
        }


def channel_damage(
    series: ArrayLike,
    settings: CountSettings | None = None,
    slopes: Sequence[float] = DEFAULT_SLOPES,
    n_eq: float = DEFAULT_N_EQ,
    sample_rate_hz: float | None = None,
) -> ChannelDamage:
    """Count `series` and report its pseudo-damage and damage-equivalent range for every slope."""
    ks = check_slopes(slopes)
    count = count_cycles(series, settings)
    with np.errstate(over="ignore"):
        pd = {k_key(k): pseudo_damage(count.ranges, count.counts, k) for k in ks}
    overflow = [k for k, v in pd.items() if not math.isfinite(v)]
    if overflow:
        raise InvalidInput(
            f"pseudo-damage at k = {', '.join(overflow)} overflows float64 (largest range "
            f"{float(count.ranges.max()):g}): express the channel in a larger unit or use smaller slopes"
        )
    eq = {k_key(k): damage_equivalent_range(pd[k_key(k)], k, n_eq) for k in ks}
    duration = None if sample_rate_hz is None else (count.n_samples - 1) / sample_rate_hz
    return ChannelDamage(count, ks, pd, eq, float(n_eq), duration)


def damage_ratio(kept: float, source: float) -> float | None:
    """kept / source, None when the source does no damage (nothing to keep)."""
    return None if source <= 0.0 else kept / source
