"""Pre-flight checks run before a rig is enabled: the reference is safe and the rig is ready.

A refused pre-flight ends the run `failed` with the reasons below and the rig never moves.
Reference positions are in actuator coordinates (0 = fully retracted; the server's
references hold `mid_stroke_m` at rest), the same coordinate the supervisor and the rig use.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from roadlab_core.loop_rate import LOOP_RATE_HZ
from roadlab_core.wire.reference_samples import ReferenceSamples


@dataclass(frozen=True)
class Envelope:
    """What pre-flight holds a reference and a rig to (SI)."""

    stroke_m: float
    mid_stroke_m: float
    stroke_margin_m: float
    max_velocity_m_s: float
    max_acceleration_m_s2: float
    loop_rate_hz: float = LOOP_RATE_HZ
    rest_position_tol_m: float = 0.5e-3  # start and end must agree within this (the hold)
    rest_velocity_tol_m_s: float = 1e-3  # "at rest": |v| below this at both ends
    rest_acceleration_tol_m_s2: float = 0.05  # "at rest": |a| below this at both ends
    initial_position_tol_m: float = 2e-3  # measured position vs reference start before enabling

    @classmethod
    def from_rig(cls, rig: dict[str, Any], limits: dict[str, Any] | None = None, **kw: Any) -> Envelope:
        """From a RigRead-like dict (geometry + limits); `limits` (the run's effective limits) wins."""
        geometry = rig.get("geometry", {})
        lim = dict(rig.get("limits", {}))
        lim.update({k: v for k, v in (limits or {}).items() if v is not None})
        return cls(
            stroke_m=float(geometry.get("stroke_m", 0.125)),
            mid_stroke_m=float(geometry.get("mid_stroke_m", 0.0625)),
            stroke_margin_m=float(lim.get("stroke_margin_m", 0.005)),
            max_velocity_m_s=float(lim.get("max_velocity_m_s", 0.3)),
            max_acceleration_m_s2=float(lim.get("max_acceleration_m_s2", 40.0)),
            **kw,
        )


@dataclass(frozen=True)
class Check:
    name: str
    ok: bool
    detail: str


@dataclass(frozen=True)
class PreflightReport:
    checks: tuple[Check, ...] = field(default_factory=tuple)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    @property
    def reason(self) -> str:
        """The failed checks in one line ("" when all passed)."""
        return "; ".join(f"{c.name}: {c.detail}" for c in self.checks if not c.ok)

    def as_dict(self) -> list[dict[str, Any]]:
        return [{"name": c.name, "ok": c.ok, "detail": c.detail} for c in self.checks]


_ACT = ("front", "rear")


def _worst(arr: NDArray[np.float64]) -> tuple[float, int, int]:
    """max |arr| over (N, 2) with its sample index and actuator."""
    flat = int(np.argmax(np.abs(arr)))
    k, i = divmod(flat, arr.shape[1])
    return float(abs(arr[k, i])), k, i


def check_reference(ref: ReferenceSamples, env: Envelope) -> list[Check]:
    """Static checks on the reference alone; every check reports, none short-circuits."""
    checks: list[Check] = []
    arrays = {"t_s": ref.t_s, "x_m": ref.x_m, "v_m_s": ref.v_m_s, "a_m_s2": ref.a_m_s2, "j_m_s3": ref.j_m_s3}
    bad = [k for k, a in arrays.items() if not np.all(np.isfinite(a))]
    checks.append(
        Check(
            "finite", not bad, "all samples finite" if not bad else f"non-finite values in {', '.join(bad)}"
        )
    )
    if bad:
        return checks
    dt = np.diff(ref.t_s)
    expected = 1.0 / env.loop_rate_hz
    uniform = bool(np.all(np.abs(dt - expected) <= 1e-6 * max(1.0, ref.t_s[-1]) + 1e-9))
    checks.append(
        Check(
            "loop_rate",
            uniform,
            f"sampled at {env.loop_rate_hz:g} Hz"
            if uniform
            else f"samples must be {expected:.6g} s apart (loop rate {env.loop_rate_hz:g} Hz); got {dt.min():.6g}..{dt.max():.6g} s",
        )
    )
    x_act = ref.x_m
    lo, hi = env.stroke_margin_m, env.stroke_m - env.stroke_margin_m
    over = np.maximum(lo - x_act, x_act - hi)
    worst, k, i = _worst(np.maximum(over, 0.0))
    checks.append(
        Check(
            "stroke",
            worst <= 0.0,
            f"within [{lo * 1e3:.1f}, {hi * 1e3:.1f}] mm (stroke {env.stroke_m * 1e3:.1f} mm, margin "
            f"{env.stroke_margin_m * 1e3:.1f} mm)"
            if worst <= 0.0
            else f"{_ACT[i]} reaches {x_act[k, i] * 1e3:.2f} mm at t = {ref.t_s[k]:.3f} s, outside "
            f"[{lo * 1e3:.1f}, {hi * 1e3:.1f}] mm (stroke with margin)",
        )
    )
    for name, arr, limit, unit in (
        ("velocity", ref.v_m_s, env.max_velocity_m_s, "m/s"),
        ("acceleration", ref.a_m_s2, env.max_acceleration_m_s2, "m/s^2"),
    ):
        peak, k, i = _worst(arr)
        ok = peak <= limit
        checks.append(
            Check(
                name,
                ok,
                f"peak {peak:.4g} {unit} <= {limit:.4g} {unit}"
                if ok
                else f"{_ACT[i]} peak {peak:.4g} {unit} at t = {ref.t_s[k]:.3f} s exceeds {limit:.4g} {unit}",
            )
        )
    # derivatives consistent with positions (catches unit slips and mismatched columns)
    if ref.n >= 3:
        v_num = np.gradient(ref.x_m, ref.t_s, axis=0)
        mismatch, k, i = _worst(v_num - ref.v_m_s)
        tol = 0.05 * float(np.max(np.abs(ref.v_m_s))) + 1e-3
        ok = mismatch <= tol
        checks.append(
            Check(
                "derivatives",
                ok,
                "velocity consistent with positions"
                if ok
                else f"{_ACT[i]} velocity differs from d/dt of position by {mismatch:.4g} m/s at t = {ref.t_s[k]:.3f} s",
            )
        )
    problems = []
    for end, k in (("start", 0), ("end", -1)):
        for i in range(2):
            if abs(ref.v_m_s[k, i]) > env.rest_velocity_tol_m_s:
                problems.append(f"{_ACT[i]} {end} velocity {ref.v_m_s[k, i]:.4g} m/s (not at rest)")
            if abs(ref.a_m_s2[k, i]) > env.rest_acceleration_tol_m_s2:
                problems.append(f"{_ACT[i]} {end} acceleration {ref.a_m_s2[k, i]:.4g} m/s^2 (not at rest)")
    for i in range(2):
        gap = abs(ref.x_m[-1, i] - ref.x_m[0, i])
        if gap > env.rest_position_tol_m:
            problems.append(f"{_ACT[i]} ends {gap * 1e3:.2f} mm away from where it starts (no hold)")
    checks.append(
        Check(
            "fades",
            not problems,
            "starts and ends at rest at the hold position"
            if not problems
            else "missing fade-in/out: " + ", ".join(problems),
        )
    )
    return checks


@dataclass(frozen=True)
class Readiness:
    """What a rig backend reports before enabling."""

    ready: bool
    reason: str


def check_rig(
    readiness: Readiness, meas: NDArray[np.float64], ref: ReferenceSamples, env: Envelope
) -> list[Check]:
    """Rig ready, and command equals feedback: the measured start position (2, 3) matches the reference."""
    checks = [Check("rig_ready", readiness.ready, readiness.reason)]
    x_meas = np.asarray(meas, dtype=np.float64)[:, 0]
    x_start = ref.x_m[0]
    if not np.all(np.isfinite(x_meas)):
        checks.append(Check("initial_position", False, f"position feedback not finite: {x_meas.tolist()}"))
        return checks
    gap = np.abs(x_meas - x_start)
    i = int(np.argmax(gap))
    ok = bool(gap[i] <= env.initial_position_tol_m)
    checks.append(
        Check(
            "initial_position",
            ok,
            f"feedback within {env.initial_position_tol_m * 1e3:.1f} mm of the reference start"
            if ok
            else f"{_ACT[i]} at {x_meas[i] * 1e3:.2f} mm but the reference starts at {x_start[i] * 1e3:.2f} mm "
            f"(more than {env.initial_position_tol_m * 1e3:.1f} mm apart): enabling would jump",
        )
    )
    return checks


def run_preflight(
    ref: ReferenceSamples, env: Envelope, readiness: Readiness, meas: NDArray[np.float64]
) -> PreflightReport:
    """All pre-flight checks; `report.ok` False means: do not enable, fail the run with `report.reason`."""
    checks = check_reference(ref, env)
    if all(c.ok for c in checks):
        checks += check_rig(readiness, meas, ref, env)
    return PreflightReport(tuple(checks))
