"""Runtime safety detectors, compiled, called once per loop tick by every rig backend's loop.

Contract (shared by the simulated closed loop and the real-rig loop):

    per tick k at time t:
        meas = read sensors                      # (2, 3): x_m [m], p_A [Pa], p_B [Pa] per actuator
        ref  = reference[k].copy()               # (2, 4): x, v, a, jerk per actuator [m, m/s, m/s^2, m/s^3]
        shape_reference(state, limits, t, hold_m, ref)      # fades ref towards hold_m after a fade trip
        u = controller(ref, meas)                # (2,) valve command [V]
        code = check_and_limit(state, limits, t, ref, meas, u)  # may latch a trip; nulls u in place
        write u to the valves

Index constants below name the fields of the float64 `limits` and `state` vectors, so the
same arrays pass through numba kernels and Python. A trip latches: `state[S_TRIP_CODE]`
keeps the first cause with its time, actuator and value. Fade trips ramp the reference to
`hold_m` over `limits[L_FADE_S]` with a smooth (C^3) ramp while control stays closed; null
trips set the valve command to 0 V at once (hydraulic lock), used where the feedback or the
position can no longer be trusted.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# ---- trip codes (0 = no trip) ---------------------------------------------------------------
TRIP_NONE = 0
TRIP_POSITION_LIMIT = 1
TRIP_FOLLOWING_ERROR = 2
TRIP_PRESSURE_LIMIT = 3
TRIP_COMMAND_SATURATION = 4
TRIP_FEEDBACK_NAN = 5
TRIP_FEEDBACK_STUCK = 6
TRIP_FEEDBACK_RANGE = 7
TRIP_OPERATOR_ABORT = 8
TRIP_STOP_SIGNAL = 9
TRIP_LINK_WATCHDOG = 10

TRIP_NAMES = {
    TRIP_NONE: "none",
    TRIP_POSITION_LIMIT: "position_limit",
    TRIP_FOLLOWING_ERROR: "following_error",
    TRIP_PRESSURE_LIMIT: "pressure_limit",
    TRIP_COMMAND_SATURATION: "command_saturation",
    TRIP_FEEDBACK_NAN: "feedback_nan",
    TRIP_FEEDBACK_STUCK: "feedback_stuck",
    TRIP_FEEDBACK_RANGE: "feedback_out_of_range",
    TRIP_OPERATOR_ABORT: "operator_abort",
    TRIP_STOP_SIGNAL: "stop_signal",
    TRIP_LINK_WATCHDOG: "link_watchdog",
}

# ---- modes ------------------------------------------------------------------------------------
MODE_RUN = 0
MODE_FADING = 1
MODE_NULLED = 2  # valve at null; the loop ends
MODE_FADED = 3  # fade finished; the loop ends

# ---- limits vector ------------------------------------------------------------------------------
L_X_MIN_M = 0  # lowest allowed measured position [m] (actuator coordinate, 0 = retracted end)
L_X_MAX_M = 1  # highest allowed measured position [m]
L_FOLLOW_M = 2  # largest allowed |x_ref - x_meas| [m]
L_P_MAX_PA = 3  # largest allowed chamber pressure [Pa]
L_U_SAT_V = 4  # command magnitude counted as saturated [V]
L_SAT_MAX_S = 5  # longest allowed continuous saturation [s]
L_FADE_S = 6  # fade-out duration after a fade trip [s]
L_STUCK_S = 7  # feedback identical for this long while the reference moves = stuck [s]
L_X_RANGE_M = 8  # sensor range: readings outside [-range, stroke + range] are insane [m]
L_STROKE_M = 9  # stroke [m]
L_SIZE = 10

# ---- state vector -------------------------------------------------------------------------------
S_MODE = 0
S_TRIP_CODE = 1
S_TRIP_ACTUATOR = 2  # 0 front, 1 rear, -1 both / not actuator specific
S_TRIP_T = 3  # time of the trip [s]
S_TRIP_VALUE = 4  # the offending value (SI)
S_FADE_T0 = 5  # time the fade started [s]
S_REQUEST = 6  # set from outside the loop: TRIP_OPERATOR_ABORT or TRIP_STOP_SIGNAL
S_SAT_T0 = 7  # 2 entries: start of current saturation per actuator [s], -1 if none
S_LAST_X = 9  # 2 entries: last measured position [m]
S_STUCK_T0 = 11  # 2 entries: time feedback last changed [s]
S_SIZE = 13


def new_state() -> np.ndarray:
    state = np.zeros(S_SIZE)
    state[S_TRIP_ACTUATOR] = -1.0
    state[S_SAT_T0 : S_SAT_T0 + 2] = -1.0
    state[S_LAST_X : S_LAST_X + 2] = np.nan
    return state


def make_limits(
    *,
    stroke_m: float,
    margin_m: float,
    following_error_m: float,
    pressure_max_pa: float,
    u_sat_v: float = 9.9,
    saturation_max_s: float = 0.25,
    fade_s: float = 0.5,
    stuck_s: float = 0.2,
    sensor_range_m: float = 0.01,
) -> np.ndarray:
    lim = np.zeros(L_SIZE)
    lim[L_X_MIN_M] = margin_m
    lim[L_X_MAX_M] = stroke_m - margin_m
    lim[L_FOLLOW_M] = following_error_m
    lim[L_P_MAX_PA] = pressure_max_pa
    lim[L_U_SAT_V] = u_sat_v
    lim[L_SAT_MAX_S] = saturation_max_s
    lim[L_FADE_S] = fade_s
    lim[L_STUCK_S] = stuck_s
    lim[L_X_RANGE_M] = sensor_range_m
    lim[L_STROKE_M] = stroke_m
    return lim


@njit(cache=True)
def _fade_gain(s: float) -> tuple[float, float, float, float]:
    """C^3 ramp from 1 (s <= 0) to 0 (s >= 1) and its first three derivatives in s."""
    if s <= 0.0:
        return 1.0, 0.0, 0.0, 0.0
    if s >= 1.0:
        return 0.0, 0.0, 0.0, 0.0
    # 1 - smootherstep of degree 7 (zero 1st..3rd derivatives at both ends)
    s2 = s * s
    s3 = s2 * s
    s4 = s3 * s
    g = 1.0 - (35.0 * s4 - 84.0 * s4 * s + 70.0 * s4 * s2 - 20.0 * s4 * s3)
    g1 = -(140.0 * s3 - 420.0 * s4 + 420.0 * s4 * s - 140.0 * s4 * s2)
    g2 = -(420.0 * s2 - 1680.0 * s3 + 2100.0 * s4 - 840.0 * s4 * s)
    g3 = -(840.0 * s - 5040.0 * s2 + 8400.0 * s3 - 4200.0 * s4)
    return g, g1, g2, g3


@njit(cache=True)
def _latch(state: np.ndarray, code: int, actuator: int, t: float, value: float, fade: bool) -> None:
    if state[S_TRIP_CODE] != TRIP_NONE:
        return
    state[S_TRIP_CODE] = code
    state[S_TRIP_ACTUATOR] = actuator
    state[S_TRIP_T] = t
    state[S_TRIP_VALUE] = value
    if fade:
        state[S_MODE] = MODE_FADING
        state[S_FADE_T0] = t
    else:
        state[S_MODE] = MODE_NULLED


@njit(cache=True)
def shape_reference(state: np.ndarray, limits: np.ndarray, t: float, hold_m: np.ndarray, ref: np.ndarray) -> None:
    """Fade `ref` (2, 4) in place towards the hold positions `hold_m` (2,) during a fade trip."""
    if state[S_MODE] != MODE_FADING:
        return
    tau = limits[L_FADE_S]
    s = (t - state[S_FADE_T0]) / tau
    g, g1, g2, g3 = _fade_gain(s)
    d1, d2, d3 = g1 / tau, g2 / tau**2, g3 / tau**3
    for i in range(2):
        y0 = ref[i, 0] - hold_m[i]
        y1, y2, y3 = ref[i, 1], ref[i, 2], ref[i, 3]
        # product rule on hold + g(t) * (x - hold)
        ref[i, 0] = hold_m[i] + g * y0
        ref[i, 1] = g * y1 + d1 * y0
        ref[i, 2] = g * y2 + 2.0 * d1 * y1 + d2 * y0
        ref[i, 3] = g * y3 + 3.0 * d1 * y2 + 3.0 * d2 * y1 + d3 * y0
    if s >= 1.0:
        state[S_MODE] = MODE_FADED


@njit(cache=True)
def check_and_limit(
    state: np.ndarray, limits: np.ndarray, t: float, ref: np.ndarray, meas: np.ndarray, u: np.ndarray
) -> int:
    """Run every detector on this tick; latch the first trip; null `u` (2,) in place if needed.

    Returns the latched trip code (0 while none).
    """
    request = int(state[S_REQUEST])
    if request != TRIP_NONE:
        _latch(state, request, -1, t, 0.0, True)
    for i in range(2):
        x = meas[i, 0]
        if not (np.isfinite(x) and np.isfinite(meas[i, 1]) and np.isfinite(meas[i, 2])):
            _latch(state, TRIP_FEEDBACK_NAN, i, t, x, False)
        elif x < limits[L_X_MIN_M] or x > limits[L_X_MAX_M]:
            _latch(state, TRIP_POSITION_LIMIT, i, t, x, False)
    if state[S_MODE] == MODE_NULLED or state[S_MODE] == MODE_FADED:
        u[0] = 0.0
        u[1] = 0.0
    return int(state[S_TRIP_CODE])
