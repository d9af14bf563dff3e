"""Trip records (what tripped, when, at which value) and the reset rule for a latched trip.

Python side of the per-tick supervisor in `runtime.py`: it reads the latched fields of the
`state` vector into plain dicts for the run report (`safety_events` of the worker protocol)
and clears a latch only when its cause is gone.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rig_worker.link.protocol import describe_status
from rig_worker.safety import runtime as rt

ACTUATOR_NAMES = {0: "front", 1: "rear"}
_CHANNEL_NAMES = {
    rt.CH_NONE: None,
    rt.CH_POSITION: "x",
    rt.CH_P_A: "p_A",
    rt.CH_P_B: "p_B",
    rt.CH_COMMAND: "u",
    rt.CH_ERROR: "e",
    rt.CH_DURATION: "duration",
}
_CHANNEL_UNITS = {
    rt.CH_NONE: None,
    rt.CH_POSITION: "m",
    rt.CH_P_A: "Pa",
    rt.CH_P_B: "Pa",
    rt.CH_COMMAND: "V",
    rt.CH_ERROR: "m",
    rt.CH_DURATION: "s",
}
_REACTION = {True: "fading out to hold", False: "valves nulled"}


class ResetRefused(Exception):
    """A latched trip cannot be reset because its cause persists (the message says which)."""


def _fmt(value: float, unit: str | None) -> str:
    if not math.isfinite(value):
        return str(value)
    if unit == "Pa":
        return f"{value / 1e5:.2f} bar ({value:.4g} Pa)"
    if unit == "m":
        return f"{value * 1e3:.3f} mm"
    return f"{value:.4g} {unit or ''}".rstrip()


def _message(
    code: int,
    actuator: str | None,
    channel: int,
    value: float,
    t_s: float,
    limits: np.ndarray | None,
    frequency_hz: float | None = None,
) -> str:
    who = f"{actuator} actuator" if actuator else "rig"
    unit = _CHANNEL_UNITS.get(channel)
    sig = _CHANNEL_NAMES.get(channel)
    val = _fmt(value, unit)
    lim = limits
    what: str
    if code == rt.TRIP_POSITION_LIMIT:
        bounds = (
            f" outside [{_fmt(lim[rt.L_X_MIN_M], 'm')}, {_fmt(lim[rt.L_X_MAX_M], 'm')}]"
            if lim is not None
            else ""
        )
        what = f"{who} position {val}{bounds}"
    elif code == rt.TRIP_FOLLOWING_ERROR:
        bound = f" exceeds {_fmt(lim[rt.L_FOLLOW_M], 'm')}" if lim is not None else ""
        what = f"{who} following error {val}{bound}"
    elif code == rt.TRIP_PRESSURE_LIMIT:
        bound = f" above {_fmt(lim[rt.L_P_MAX_PA], 'Pa')}" if lim is not None else ""
        what = f"{who} chamber pressure {sig} {val}{bound}"
    elif code == rt.TRIP_COMMAND_SATURATION:
        what = f"{who} valve command saturated for {val}"
        if lim is not None:
            what += f" (|u| >= {lim[rt.L_U_SAT_V]:.3g} V, allowed {lim[rt.L_SAT_MAX_S]:.3g} s)"
    elif code == rt.TRIP_FEEDBACK_NAN:
        what = f"{who} feedback {sig} is not a number ({val})"
    elif code == rt.TRIP_FEEDBACK_STUCK:
        what = f"{who} position feedback stuck at {val} while the reference moves"
    elif code == rt.TRIP_FEEDBACK_RANGE:
        what = f"{who} feedback {sig} reads {val}, outside the sensor's range"
    elif code == rt.TRIP_OPERATOR_ABORT:
        what = "operator abort"
    elif code == rt.TRIP_STOP_SIGNAL:
        what = "worker asked to stop (SIGTERM)"
    elif code == rt.TRIP_LEASE_LOST:
        what = "worker lost its lease on the run"
    elif code == rt.TRIP_LINK_WATCHDOG:
        what = "rig link watchdog: no fresh frame" + (
            f" for {val}" if math.isfinite(value) and value > 0 else ""
        )
    elif code == rt.TRIP_RIG_STATUS:
        what = f"rig reports {describe_status(int(value))}" if math.isfinite(value) else "rig status fault"
    elif code == rt.TRIP_COMMAND_INVALID:
        what = f"{who} controller produced an invalid command ({val})"
    elif code == rt.TRIP_OSCILLATION:
        hz = f" near {frequency_hz:.0f} Hz" if frequency_hz is not None else ""
        what = f"{who} oscillates (limit cycle){hz}: valve command band rms {val} that the reference does not explain"
        if lim is not None:
            what += (
                f" (> {lim[rt.L_OSC_FLOOR_V]:.3g} V and {lim[rt.L_OSC_RATIO]:.3g} x the reference's, "
                f"for {lim[rt.L_OSC_HOLD_S]:.3g} s)"
            )
    else:
        what = f"trip code {code}"
    return f"{what} at t = {t_s:.3f} s; {_REACTION[code in rt.FADE_TRIPS]}"


def _record(
    code: int,
    actuator_idx: int,
    t_s: float,
    value: float,
    channel: int,
    limits: np.ndarray | None,
    frequency_hz: float | None = None,
) -> dict[str, Any]:
    actuator = ACTUATOR_NAMES.get(actuator_idx)
    record = {
        "code": code,
        "name": rt.TRIP_NAMES.get(code, f"code_{code}"),
        "actuator": actuator_idx if actuator_idx in ACTUATOR_NAMES else None,
        "actuator_name": actuator,
        "t_s": t_s,
        "value": value if math.isfinite(value) else None,
        "unit": _CHANNEL_UNITS.get(channel),
        "channel": _CHANNEL_NAMES.get(channel),
        "reaction": "fade" if code in rt.FADE_TRIPS else "null",
        "message": _message(code, actuator, channel, value, t_s, limits, frequency_hz),
    }
    if code == rt.TRIP_OSCILLATION:
        record["frequency_hz"] = frequency_hz
    return record


def trip_record(state: np.ndarray, limits: np.ndarray | None = None) -> dict[str, Any] | None:
    """The latched trip as a dict, None if none.

    Keys: code, name (runtime.TRIP_NAMES), actuator (0 front, 1 rear, None: not actuator
    specific), actuator_name ("front"/"rear"/None), t_s [s], value (SI, None if not finite),
    unit, channel, reaction ("fade"/"null"), message (one plain sentence for the operator);
    an oscillation trip also has frequency_hz (centre of the band that tripped).

    `limits` (optional) lets the message quote the threshold that was crossed.
    """
    code = int(state[rt.S_TRIP_CODE])
    if code == rt.TRIP_NONE:
        return None
    return _record(
        code,
        int(state[rt.S_TRIP_ACTUATOR]),
        float(state[rt.S_TRIP_T]),
        float(state[rt.S_TRIP_VALUE]),
        int(state[rt.S_TRIP_CHANNEL]),
        limits,
        _oscillation_hz(state),
    )


def _oscillation_hz(state: np.ndarray) -> float | None:
    hz = float(state[rt.S_OSC_HZ]) if state.size > rt.S_OSC_HZ else math.nan
    return hz if math.isfinite(hz) else None


def trip_records(state: np.ndarray, limits: np.ndarray | None = None) -> list[dict[str, Any]]:
    """Every safety event of the run: the latched trip, then a null escalation during its fade."""
    first = trip_record(state, limits)
    if first is None:
        return []
    events = [first]
    esc = int(state[rt.S_ESC_CODE])
    if esc != rt.TRIP_NONE:
        rec = _record(
            esc,
            int(state[rt.S_ESC_ACTUATOR]),
            float(state[rt.S_ESC_T]),
            float(state[rt.S_ESC_VALUE]),
            int(state[rt.S_ESC_CHANNEL]),
            limits,
        )
        rec["message"] += " (escalated the running fade)"
        events.append(rec)
    return events


def persisting_causes(
    state: np.ndarray, limits: np.ndarray, meas: np.ndarray, *, t_s: float | None = None
) -> list[str]:
    """Reasons the latched trip may not be reset now; empty when the rig reads sane and within limits.

    meas : (2, 3) a fresh reading x [m], p_A [Pa], p_B [Pa] per actuator
    t_s : current loop time [s], needed to judge the link watchdog
    """
    meas = np.asarray(meas, dtype=np.float64)
    if meas.shape != (2, 3):
        raise ValueError(f"meas must have shape (2, 3), got {meas.shape}")
    causes: list[str] = []
    request = int(state[rt.S_REQUEST])
    if request != rt.TRIP_NONE:
        causes.append(f"request {rt.TRIP_NAMES.get(request, request)} still pending")
    p_hi = rt.PRESSURE_SENSOR_HIGH_FRACTION * limits[rt.L_P_SENSOR_MAX_PA]
    p_lo = rt.PRESSURE_SENSOR_LOW_FRACTION * limits[rt.L_P_SENSOR_MAX_PA]
    for i, name in ACTUATOR_NAMES.items():
        x, p_a, p_b = meas[i]
        if not np.all(np.isfinite(meas[i])):
            causes.append(f"{name} feedback is not finite")
            continue
        if x < -limits[rt.L_X_RANGE_M] or x > limits[rt.L_STROKE_M] + limits[rt.L_X_RANGE_M]:
            causes.append(f"{name} position {_fmt(x, 'm')} outside the sensor's range")
        elif x < limits[rt.L_X_MIN_M] or x > limits[rt.L_X_MAX_M]:
            causes.append(f"{name} position {_fmt(x, 'm')} outside the position limits")
        for label, p in (("p_A", p_a), ("p_B", p_b)):
            if p < p_lo or p > p_hi:
                causes.append(f"{name} {label} {_fmt(p, 'Pa')} outside the sensor's range")
            elif p > limits[rt.L_P_MAX_PA]:
                causes.append(f"{name} {label} {_fmt(p, 'Pa')} above the pressure limit")
    code = int(state[rt.S_TRIP_CODE])
    codes = {code, int(state[rt.S_ESC_CODE])}
    if rt.TRIP_FEEDBACK_STUCK in codes:
        for prefix in ("TRIP", "ESC"):
            c = int(state[getattr(rt, f"S_{prefix}_CODE")])
            a = int(state[getattr(rt, f"S_{prefix}_ACTUATOR")])
            v = float(state[getattr(rt, f"S_{prefix}_VALUE")])
            if c == rt.TRIP_FEEDBACK_STUCK and a in ACTUATOR_NAMES and meas[a, 0] == v:
                causes.append(f"{ACTUATOR_NAMES[a]} position still reads exactly {_fmt(v, 'm')} (stuck)")
    if rt.TRIP_LINK_WATCHDOG in codes:
        timeout = limits[rt.L_LINK_TIMEOUT_S]
        last = state[rt.S_LINK_T]
        if t_s is None:
            causes.append("link watchdog: the current time is needed to judge the link")
        elif timeout > 0 and last >= 0 and t_s - last > timeout:
            causes.append(f"link watchdog: still no fresh frame for {t_s - last:.3f} s")
    return causes


def reset(state: np.ndarray, limits: np.ndarray, meas: np.ndarray, *, t_s: float | None = None) -> None:
    """Clear a latched trip in place, back to MODE_RUN; raises ResetRefused while its cause persists.

    meas : (2, 3) fresh reading x [m], p_A [Pa], p_B [Pa]. Refuses while any reading is
    insane or beyond a limit, while an abort/stop request is pending (clear
    `state[S_REQUEST]` first), while a stuck sensor still reads the stuck value, or while
    the link is still stale.
    """
    causes = persisting_causes(state, limits, meas, t_s=t_s)
    if causes:
        record = trip_record(state, limits)
        what = record["name"] if record else "supervisor"
        raise ResetRefused(f"cannot reset {what}: " + "; ".join(causes))
    fresh = rt.new_state()
    link_t = state[rt.S_LINK_T]
    state[:] = fresh
    state[rt.S_LINK_T] = link_t
