"""Effective run limits (rig limits tightened by per-run overrides) and the reference pre-check."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from server.errors import BadInput
from server.rigs.schemas import RigGeometry, RigLimitOverrides, RigLimits

# Overrides may only make a run safer than its rig: these get larger, all others smaller.
_RAISE_ONLY = frozenset({"stroke_margin_m"})
_REL_TOL = 1e-9  # references shaped exactly to a limit must pass


def effective_limits(rig_limits: RigLimits, overrides: RigLimitOverrides) -> RigLimits:
    """The rig's limits with the run's overrides applied; BadInput if an override loosens one."""
    merged = rig_limits.model_dump()
    for name, value in overrides.model_dump(exclude_none=True).items():
        current = merged[name]
        looser = value < current if name in _RAISE_ONLY else value > current
        if looser:
            raise BadInput(
                f"limits.{name} = {value!r} would loosen the rig's limit {current!r}; "
                "a run may only tighten its rig's limits (change the rig to loosen them)"
            )
        merged[name] = value
    return RigLimits(**merged)


@dataclass(frozen=True)
class ReferencePeaks:
    """Extremes of a reference per actuator (0 front, 1 rear), SI.

    x_min_m, x_max_m : (2,) lowest / highest position [m, actuator coordinate: 0 = retracted]
    v_max_m_s : (2,) largest |velocity| [m/s]
    a_max_m_s2 : (2,) largest |acceleration| [m/s^2]
    finite : all samples finite
    """

    x_min_m: NDArray[np.float64]
    x_max_m: NDArray[np.float64]
    v_max_m_s: NDArray[np.float64]
    a_max_m_s2: NDArray[np.float64]
    finite: bool

    @classmethod
    def from_usage(cls, usage: dict[str, Any]) -> ReferencePeaks:
        """From a stored `roadlab_core.signal.reference.ReferenceUsage.to_dict()` (peaks on a dense grid)."""
        try:
            return cls(
                x_min_m=np.asarray(usage["x_min_m"], dtype=float),
                x_max_m=np.asarray(usage["x_max_m"], dtype=float),
                v_max_m_s=np.abs(np.asarray(usage["peak_velocity_m_s"], dtype=float)),
                a_max_m_s2=np.abs(np.asarray(usage["peak_acceleration_m_s2"], dtype=float)),
                finite=True,
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise BadInput(f"reference has no usable envelope usage record ({exc})") from None

    @classmethod
    def from_samples(
        cls, x_m: NDArray[np.float64], v_m_s: NDArray[np.float64], a_m_s2: NDArray[np.float64]
    ) -> ReferencePeaks:
        """x_m, v_m_s, a_m_s2 : (N, 2) position [m, actuator coordinate] and its derivatives."""
        finite = bool(np.isfinite(x_m).all() and np.isfinite(v_m_s).all() and np.isfinite(a_m_s2).all())
        return cls(
            x_min_m=np.nanmin(x_m, axis=0),
            x_max_m=np.nanmax(x_m, axis=0),
            v_max_m_s=np.nanmax(np.abs(v_m_s), axis=0),
            a_max_m_s2=np.nanmax(np.abs(a_m_s2), axis=0),
            finite=finite,
        )


def envelope_violations(peaks: ReferencePeaks, geometry: RigGeometry, limits: RigLimits) -> list[str]:
    """Reasons the reference does not fit the rig's envelope; empty when it fits."""
    if not peaks.finite:
        return ["reference contains non-finite samples"]
    low = limits.stroke_margin_m  # lowest allowed position [m]
    high = geometry.stroke_m - limits.stroke_margin_m
    reasons: list[str] = []
    for i, name in enumerate(("front", "rear")):
        tol_x = _REL_TOL * geometry.stroke_m
        if peaks.x_min_m[i] < low - tol_x or peaks.x_max_m[i] > high + tol_x:
            reasons.append(
                f"{name}: positions {peaks.x_min_m[i] * 1e3:.2f}..{peaks.x_max_m[i] * 1e3:.2f} mm leave the "
                f"stroke with margin ({low * 1e3:.2f}..{high * 1e3:.2f} mm of the {geometry.stroke_m * 1e3:.1f} mm stroke)"
            )
        if peaks.v_max_m_s[i] > limits.max_velocity_m_s * (1 + _REL_TOL):
            reasons.append(
                f"{name}: peak velocity {peaks.v_max_m_s[i]:.4g} m/s exceeds the limit {limits.max_velocity_m_s:.4g} m/s"
            )
        if peaks.a_max_m_s2[i] > limits.max_acceleration_m_s2 * (1 + _REL_TOL):
            reasons.append(
                f"{name}: peak acceleration {peaks.a_max_m_s2[i]:.4g} m/s^2 exceeds the limit "
                f"{limits.max_acceleration_m_s2:.4g} m/s^2"
            )
    return reasons
