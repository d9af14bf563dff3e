"""The drive update d_{k+1} = d_k + alpha(f) Z (r - y_k) within drive limits, and the iteration loop with its stop rules.

The loop knows the rig only as `play(drive) -> response` (a run on the simulated or real rig,
or a known model in tests), so the same code is checked against the closed-form oracles
(perfect model: error (1 - alpha)^k) and drives the rig. Drives are (N, m) arrays in the drive
unit (on a road simulator: actuator displacement about mid-stroke, m), responses and targets
(N, p) in the response unit (axle accelerations, m/s^2), all sampled at `rate_hz`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from roadlab_core.errors import InvalidInput
from roadlab_core.fatigue import k_key
from roadlab_core.iteration.inverse import Gain, InverseModel
from roadlab_core.iteration.scores import (
    DEFAULT_BANDS_HZ,
    DEFAULT_DAMAGE_SLOPES,
    ChannelScores,
    score_channel,
)

_BISECTIONS = 30  # step-length bisections against the limits (resolution 1e-9)


@dataclass(frozen=True)
class DriveLimits:
    """Largest |d|, |d'| and |d''| a drive may reach (drive unit, /s, /s^2); None = no limit."""

    max_abs: float | None = None
    max_velocity: float | None = None
    max_acceleration: float | None = None

    def __post_init__(self) -> None:
        for name in ("max_abs", "max_velocity", "max_acceleration"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise InvalidInput(f"drive limit {name} must be > 0, got {v!r}")

    def violation(self, drive: NDArray[np.float64], rate_hz: float) -> str | None:
        """The first limit `drive` (N, m) exceeds (with its value), or None."""
        if self.max_abs is not None:
            peak = float(np.max(np.abs(drive)))
            if peak > self.max_abs:
                return f"drive {peak:.4g} m > {self.max_abs:.4g} m"
        if self.max_velocity is None and self.max_acceleration is None:
            return None
        v = np.gradient(drive, 1.0 / rate_hz, axis=0)
        if self.max_velocity is not None:
            peak = float(np.max(np.abs(v)))
            if peak > self.max_velocity:
                return f"velocity {peak:.4g} m/s > {self.max_velocity:.4g} m/s"
        if self.max_acceleration is not None:
            a = np.gradient(v, 1.0 / rate_hz, axis=0)
            peak = float(np.max(np.abs(a)))
            if peak > self.max_acceleration:
                return f"acceleration {peak:.4g} m/s^2 > {self.max_acceleration:.4g} m/s^2"
        return None


@dataclass(frozen=True)
class DriveStep:
    """A limited drive update: drive = previous + gain x correction, gain in [0, 1]."""

    drive: NDArray[np.float64]
    correction: NDArray[np.float64]
    gain: float
    limited_by: str | None


def limit_step(
    drive: NDArray[np.float64], correction: NDArray[np.float64], rate_hz: float, limits: DriveLimits | None
) -> DriveStep:
    """Largest gain g in [0, 1] (bisection) with drive + g correction inside the limits."""
    if limits is None or limits.violation(drive + correction, rate_hz) is None:
        return DriveStep(drive + correction, correction, 1.0, None)
    reason = limits.violation(drive + correction, rate_hz)
    lo, hi = 0.0, 1.0
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        if limits.violation(drive + mid * correction, rate_hz) is None:
            lo = mid
        else:
            hi = mid
    return DriveStep(drive + lo * correction, correction, lo, reason)


def drive_update(
    drive: ArrayLike,
    target: ArrayLike,
    response: ArrayLike,
    inverse: InverseModel,
    rate_hz: float,
    *,
    alpha: Gain = 0.5,
    limits: DriveLimits | None = None,
    periodic: bool = False,
) -> DriveStep:
    """d_{k+1} = d_k + alpha(f) Z (r - y_k), the step shortened to stay within `limits`.

    drive (N, m), target and response (N, p); alpha a number or a function of frequency [Hz];
    periodic: the record is one period of a repeated block (see `InverseModel.apply`).
    """
    d = np.asarray(drive, dtype=float)
    error = np.asarray(target, dtype=float) - np.asarray(response, dtype=float)
    correction = inverse.apply(error, rate_hz, alpha, periodic=periodic)
    if correction.shape != d.shape:
        raise InvalidInput(f"drive has shape {d.shape}, the inverse gives drives of shape {correction.shape}")
    return limit_step(d, correction, rate_hz, limits)


@dataclass(frozen=True)
class StopRules:
    """When the iteration stops (all per channel, all channels must meet every target that is set).

    rms_error : relative RMS error at most this [1]
    peak_error : |peak error| at most this [1]
    psd_tolerance : every band's PSD ratio within 1 +/- this [1]
    damage_tolerance : pseudo-damage ratio at slope damage_k within 1 +/- this [1]
    max_iterations : drive updates after the first drive
    min_improvement, patience : stop when the worst channel's RMS error has not dropped by
        min_improvement (relative) for `patience` iterations in a row
    """

    rms_error: float | None = 0.05
    peak_error: float | None = None
    psd_tolerance: float | None = None
    damage_tolerance: float | None = None
    damage_k: float = 5.0
    max_iterations: int = 5
    min_improvement: float = 0.02
    patience: int = 2

    def __post_init__(self) -> None:
        for name in ("rms_error", "peak_error", "psd_tolerance", "damage_tolerance"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise InvalidInput(f"stop rule {name} must be > 0, got {v!r}")
        if not (isinstance(self.max_iterations, int) and 0 <= self.max_iterations <= 100):
            raise InvalidInput(f"max_iterations must be an integer 0..100, got {self.max_iterations!r}")
        if not (0 <= self.min_improvement < 1) or self.patience < 1:
            raise InvalidInput("min_improvement must be in [0, 1) and patience >= 1")

    def unmet(self, scores: Sequence[ChannelScores]) -> list[str]:
        """What is not reached yet, one entry per channel and target (empty = all targets met)."""
        out: list[str] = []
        for s in scores:
            if self.rms_error is not None and not s.rms_error <= self.rms_error:
                out.append(f"{s.name} rms error {s.rms_error:.3f}")
            if self.peak_error is not None and not abs(s.peak_error) <= self.peak_error:
                out.append(f"{s.name} peak error {s.peak_error:+.3f}")
            if self.psd_tolerance is not None:
                bad = [r for r in s.psd_ratios if r is not None and not abs(r - 1) <= self.psd_tolerance]
                if bad:
                    out.append(f"{s.name} PSD ratio {bad[0]:.3f}")
            if self.damage_tolerance is not None:
                ratio = s.damage_ratio.get(k_key(self.damage_k))
                if ratio is None or not abs(ratio - 1) <= self.damage_tolerance:
                    out.append(f"{s.name} damage ratio {'none' if ratio is None else f'{ratio:.3f}'}")
        return out


@dataclass(frozen=True)
class IterationStep:
    """One drive played: index 0 is the first drive, k the k-th update."""

    index: int
    drive: NDArray[np.float64]
    response: NDArray[np.float64]
    scores: list[ChannelScores]
    gain: float = 1.0
    limited_by: str | None = None

    @property
    def worst_rms_error(self) -> float:
        return max(s.rms_error for s in self.scores)

    def to_dict(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "gain": self.gain,
            "limited_by": self.limited_by,
            "worst_rms_error": self.worst_rms_error,
            "channels": [s.to_dict() for s in self.scores],
        }


@dataclass(frozen=True)
class IterationResult:
    """The iterations played, why they stopped and which drive is best (lowest worst-channel RMS error)."""

    steps: list[IterationStep]
    stop_reason: str
    converged: bool
    best_index: int
    unmet: list[str] = field(default_factory=list)

    @property
    def best(self) -> IterationStep:
        return self.steps[self.best_index]


def score_response(
    target: NDArray[np.float64],
    response: NDArray[np.float64],
    rate_hz: float,
    names: Sequence[str],
    *,
    bands_hz: Sequence[tuple[float, float]] = DEFAULT_BANDS_HZ,
    damage_slopes: Sequence[float] = DEFAULT_DAMAGE_SLOPES,
    score_band_hz: tuple[float, float] | None = None,
) -> list[ChannelScores]:
    """Every score of every channel of one response (N, p) against the target (N, p)."""
    return [
        score_channel(
            names[c],
            target[:, c],
            response[:, c],
            rate_hz,
            bands_hz=bands_hz,
            slopes=damage_slopes,
            band_hz=score_band_hz,
        )
        for c in range(target.shape[1])
    ]


def stop_reason(worst_errors: Sequence[float], last: Sequence[ChannelScores], rules: StopRules) -> str | None:
    """Why the iteration stops after the drives whose worst-channel RMS errors are `worst_errors`
    (index 0 = the first drive; `last` the scores of the latest), or None to play another update.

    Every target met; or the worst channel has not improved on the best before it by
    `min_improvement` for `patience` updates in a row; or `max_iterations` updates were played."""
    if not rules.unmet(last):
        return "every target met"
    stalled = 0
    for k in range(1, len(worst_errors)):
        if worst_errors[k] > min(worst_errors[:k]) * (1.0 - rules.min_improvement):
            stalled += 1
        else:
            stalled = 0
    if stalled >= rules.patience:
        return f"no improvement of the worst channel's RMS error by {rules.min_improvement:.0%} for {stalled} iterations"
    if len(worst_errors) - 1 >= rules.max_iterations:
        return f"reached the limit of {rules.max_iterations} iterations"
    return None


Play = Callable[[NDArray[np.float64]], NDArray[np.float64]]
Refine = Callable[[NDArray[np.float64], NDArray[np.float64], InverseModel], InverseModel]


def iterate(
    play: Play,
    target: ArrayLike,
    inverse: InverseModel,
    rate_hz: float,
    *,
    names: Sequence[str] | None = None,
    alpha: Gain = 0.5,
    first_level: float | None = 0.5,
    initial_drive: ArrayLike | None = None,
    limits: DriveLimits | None = None,
    stop: StopRules | None = None,
    refine: Refine | None = None,
    bands_hz: Sequence[tuple[float, float]] = DEFAULT_BANDS_HZ,
    on_step: Callable[[IterationStep], None] | None = None,
    periodic: bool = False,
    damage_slopes: Sequence[float] = DEFAULT_DAMAGE_SLOPES,
    score_band_hz: tuple[float, float] | None = None,
) -> IterationResult:
    """Iterate the drive until the stop rules hold.

    First drive: `initial_drive` if given, else first_level x Z r (a reduced level: the model
    is not trusted yet), or D0 = 0 with first_level None. Then each update
    d_{k+1} = d_k + alpha(f) Z (r - y_k) (see `drive_update`). `refine(drive, response, inverse)`
    may return a new inverse after each run (the FRF re-estimated from the run's pair).
    damage_slopes : slopes k of the pseudo-damage ratios scored (empty: none, the counting is the
    slowest score); a damage stop rule needs its k among them.
    score_band_hz : the band the RMS error (and the RMS stop rule) is scored in, normally the band
    the inverse corrects (None: the whole signal; see roadlab_core.iteration.scores).
    """
    rules = stop or StopRules()
    if rules.damage_tolerance is not None and rules.damage_k not in tuple(damage_slopes):
        raise InvalidInput(f"the damage stop rule's k = {rules.damage_k:g} is not among the scored slopes")
    r = np.asarray(target, dtype=float)
    if r.ndim == 1:
        r = r[:, None]
    if r.ndim != 2 or not np.all(np.isfinite(r)):
        raise InvalidInput(f"target must be a finite (N, p) array, got shape {r.shape}")
    p = r.shape[1]
    labels = list(names) if names is not None else [f"channel {i}" for i in range(p)]
    if len(labels) != p:
        raise InvalidInput(f"{len(labels)} names for {p} target channels")
    m = inverse.z.shape[1]
    if initial_drive is not None:
        drive = np.asarray(initial_drive, dtype=float).reshape(r.shape[0], m)
        step0 = DriveStep(drive, np.zeros_like(drive), 1.0, None)
    elif first_level is None:
        step0 = DriveStep(np.zeros((r.shape[0], m)), np.zeros((r.shape[0], m)), 1.0, None)
    else:
        if not (math.isfinite(first_level) and 0 < first_level <= 1):
            raise InvalidInput(f"first_level must be in (0, 1], got {first_level!r}")
        first = inverse.apply(r, rate_hz, first_level, periodic=periodic)
        step0 = limit_step(np.zeros((r.shape[0], m)), first, rate_hz, limits)

    def run(index: int, step: DriveStep) -> IterationStep:
        y = np.asarray(play(step.drive), dtype=float).reshape(r.shape)
        scores = score_response(
            r, y, rate_hz, labels, bands_hz=bands_hz, damage_slopes=damage_slopes, score_band_hz=score_band_hz
        )
        done = IterationStep(index, step.drive, y, scores, step.gain, step.limited_by)
        if on_step is not None:
            on_step(done)
        return done

    steps = [run(0, step0)]
    current = inverse
    while True:
        reason = stop_reason([s.worst_rms_error for s in steps], steps[-1].scores, rules)
        if reason is not None:
            break
        if refine is not None:
            current = refine(steps[-1].drive, steps[-1].response, current)
        last = steps[-1]
        step = drive_update(
            last.drive, r, last.response, current, rate_hz, alpha=alpha, limits=limits, periodic=periodic
        )
        steps.append(run(len(steps), step))
    unmet = rules.unmet(steps[-1].scores)
    best = int(np.argmin([s.worst_rms_error for s in steps]))
    return IterationResult(steps, reason, not unmet, best, unmet)
