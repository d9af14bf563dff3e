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
keeps the first cause with its time, actuator, channel and value. Fade trips ramp the
reference to `hold_m` over `limits[L_FADE_S]` with a smooth (C^3) ramp while control stays
closed (the ramp starts on the next tick's `shape_reference`); null trips set the valve
command to 0 V in the same tick (hydraulic lock), used where the feedback or the position
can no longer be trusted. A null cause that appears while a fade is running escalates the
fade to a null at once and is recorded as the escalation (`S_ESC_*`).

Detectors, per actuator (0 front, 1 rear), in the order they are evaluated:

| code | detector | reaction |
|---|---|---|
| `S_REQUEST` set from outside: operator abort, stop signal (SIGTERM), lease lost | request | fade |
| `S_REQUEST = TRIP_LINK_WATCHDOG`, or no fresh link frame for `L_LINK_TIMEOUT_S` | link watchdog | null |
| a physical rig's status bits: e-stop, interlock, its own limit, hydraulics lost (latched by the rig link's loop with `_latch`) | rig status | null |
| any of x, p_A, p_B not finite | feedback NaN | null |
| x outside [-L_X_RANGE_M, stroke + L_X_RANGE_M] or p outside the transducer's range | feedback out of range | null |
| x outside [L_X_MIN_M, L_X_MAX_M] | position limit | null |
| x bit-identical for L_STUCK_S while x_ref travels >= L_STUCK_V_M_S * L_STUCK_S | feedback stuck | null |
| command not finite | command invalid | null |
| |x_ref - x| > L_FOLLOW_M | following error | fade |
| max(p_A, p_B) > L_P_MAX_PA | pressure limit | fade |
| |u| >= L_U_SAT_V continuously for L_SAT_MAX_S | command saturation | fade |
| band power of u not explained by the reference, sustained for L_OSC_HOLD_S | oscillation (limit cycle) | fade |

Oscillation (limit-cycle) detector: a bank of OSC_N_BANDS band-pass filters (RBJ biquads, 0 dB
peak, Q = OSC_Q, centres OSC_BANDS_HZ, 9-150 Hz in steps of x1.5) runs on each actuator's valve
command u and on the reference velocity scaled to volts, u_r = L_OSC_KFF_V_S_M * v_r (the command
a velocity feed-forward would need for it). Each band's mean square is an exponential average
over `make_limits`' oscillation_tau_s (weight L_OSC_W per tick). A band is "unexplained" when
its rms command exceeds L_OSC_FLOOR_V AND L_OSC_RATIO times the reference's rms in the same band: power at a frequency the reference does
not contain. Any unexplained band on an actuator, without a break, for L_OSC_HOLD_S latches
TRIP_OSCILLATION (fade; the run ends `unstable`), with the band's rms command as the value and
its centre frequency in `S_OSC_HZ`. Latency bound: an oscillation whose band rms is at least
twice the floor trips within L_OSC_HOLD_S + OSC_LATENCY_SLACK_S of its onset (power averaging
and filter ring-up; tests/rig_worker/safety/test_oscillation.py). L_OSC_FLOOR_V <= 0 disables it.

Software limits never replace the rig's hardware interlocks, pressure relief and e-stop.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from roadlab_core.loop_rate import LOOP_RATE_HZ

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
TRIP_LEASE_LOST = 11  # the worker lost its lease on the run: stop driving (fade), upload nothing
TRIP_COMMAND_INVALID = 12  # the controller produced a non-finite command
TRIP_OSCILLATION = 13  # sustained command power at a frequency the reference does not contain
TRIP_RIG_STATUS = 14  # a physical rig reports e-stop, interlock, its own limit or no hydraulics (value: bits)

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
    TRIP_LEASE_LOST: "lease_lost",
    TRIP_COMMAND_INVALID: "command_invalid",
    TRIP_OSCILLATION: "oscillation",
    TRIP_RIG_STATUS: "rig_status",
}
# trips that mean the closed loop itself is unstable: the run ends "unstable", not "tripped"
UNSTABLE_TRIPS = frozenset({TRIP_OSCILLATION})

# codes whose reaction is a fade (all others null the valve)
FADE_TRIPS = frozenset(
    {
        TRIP_FOLLOWING_ERROR,
        TRIP_PRESSURE_LIMIT,
        TRIP_COMMAND_SATURATION,
        TRIP_OPERATOR_ABORT,
        TRIP_STOP_SIGNAL,
        TRIP_LEASE_LOST,
        TRIP_OSCILLATION,
    }
)
# codes that may be put in state[S_REQUEST] from outside the loop
REQUEST_CODES = frozenset({TRIP_OPERATOR_ABORT, TRIP_STOP_SIGNAL, TRIP_LEASE_LOST, TRIP_LINK_WATCHDOG})

# ---- modes ------------------------------------------------------------------------------------
MODE_RUN = 0
MODE_FADING = 1
MODE_NULLED = 2  # valve at null; the loop ends
MODE_FADED = 3  # fade finished; the loop ends

# ---- channels (which signal a trip value belongs to) -------------------------------------------
CH_NONE = -1
CH_POSITION = 0  # x [m]
CH_P_A = 1  # chamber A pressure [Pa]
CH_P_B = 2  # chamber B pressure [Pa]
CH_COMMAND = 3  # valve command [V]
CH_ERROR = 4  # following error x_ref - x [m]
CH_DURATION = 5  # a duration [s]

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
L_P_SENSOR_MAX_PA = 10  # pressure transducer full scale; readings outside [-5 %, 105 %] FS are insane [Pa]
L_STUCK_V_M_S = 11  # the reference "moves" when its mean speed over L_STUCK_S is >= this [m/s]
L_LINK_TIMEOUT_S = 12  # link watchdog: no fresh frame for this long trips (<= 0 disables) [s]
L_OSC_FLOOR_V = 13  # oscillation: band rms command counted as oscillating above this (<= 0 disables) [V]
L_OSC_RATIO = 14  # ... and above this multiple of the reference's rms in the same band [1]
L_OSC_HOLD_S = 15  # ... for this long without a break [s]
L_OSC_KFF_V_S_M = 16  # reference velocity -> command scale (~ u_max / v_max of the rig) [V s/m]
L_OSC_W = 17  # per-tick weight of the band powers' exponential average, 1 - exp(-dt / tau) [1]
OSC_N_BANDS = 8
L_OSC_BAND_HZ = 18  # OSC_N_BANDS band centres [Hz]
L_OSC_COEF = L_OSC_BAND_HZ + OSC_N_BANDS  # OSC_N_BANDS x 5 biquad coefficients b0, b1, b2, a1, a2
OSC_BANDS_HZ = tuple(9.0 * 1.5**j for j in range(OSC_N_BANDS))  # 9 ... 154 Hz
OSC_Q = 2.5  # band-pass quality: -3 dB edges at about +/-20 %, neighbours meet there
OSC_LATENCY_SLACK_S = 0.1  # detection latency beyond L_OSC_HOLD_S, band rms >= 2 x floor [s]
L_SIZE = L_OSC_COEF + 5 * OSC_N_BANDS

# ---- state vector -------------------------------------------------------------------------------
S_MODE = 0
S_TRIP_CODE = 1
S_TRIP_ACTUATOR = 2  # 0 front, 1 rear, -1 both / not actuator specific
S_TRIP_T = 3  # time of the trip [s]
S_TRIP_VALUE = 4  # the offending value (SI, see S_TRIP_CHANNEL)
S_FADE_T0 = 5  # time the fade started [s]
S_REQUEST = 6  # set from outside the loop: one of REQUEST_CODES
S_SAT_T0 = 7  # 2 entries: start of current saturation per actuator [s], -1 if none
S_LAST_X = 9  # 2 entries: last measured position [m]
S_STUCK_T0 = 11  # 2 entries: time feedback last changed (or the reference stood still) [s]
S_LINK_T = 13  # time of the last fresh link frame [s]; < 0: no link (simulated rig), watchdog off
S_TRIP_CHANNEL = 14  # CH_* of S_TRIP_VALUE
S_ESC_CODE = 15  # a null cause that escalated a running fade (0 = none)
S_ESC_ACTUATOR = 16
S_ESC_T = 17
S_ESC_VALUE = 18
S_ESC_CHANNEL = 19
S_STUCK_TRAVEL = 20  # 2 entries: reference path length since the reading last changed [m]
S_LAST_REF_X = 22  # 2 entries: last reference position [m]
S_OSC_T0 = 24  # 2 entries: start of the current unexplained-oscillation spell per actuator [s], -1 if none
S_OSC_HZ = 26  # centre frequency of the band that tripped the oscillation detector [Hz]
S_OSC_BANDS = 27  # per actuator, per band: 6 entries (u filter z1, z2, ref filter z1, z2, u power, ref power)
OSC_BAND_STATE = 6
S_SIZE = S_OSC_BANDS + 2 * OSC_N_BANDS * OSC_BAND_STATE

T_EPS_S = 1e-9  # durations are compared with this slack: tick times carry rounding error [s]
PRESSURE_SENSOR_LOW_FRACTION = -0.05  # readings below -5 % of full scale are insane
PRESSURE_SENSOR_HIGH_FRACTION = 1.05  # readings above 105 % of full scale are insane


def new_state() -> np.ndarray:
    """A fresh supervisor state (S_SIZE,) in MODE_RUN with no trip latched."""
    state = np.zeros(S_SIZE)
    state[S_TRIP_ACTUATOR] = -1.0
    state[S_TRIP_CHANNEL] = CH_NONE
    state[S_ESC_ACTUATOR] = -1.0
    state[S_ESC_CHANNEL] = CH_NONE
    state[S_SAT_T0 : S_SAT_T0 + 2] = -1.0
    state[S_LAST_X : S_LAST_X + 2] = np.nan
    state[S_LAST_REF_X : S_LAST_REF_X + 2] = np.nan
    state[S_LINK_T] = -1.0
    state[S_OSC_T0 : S_OSC_T0 + 2] = -1.0
    state[S_OSC_HZ] = np.nan
    return state


def oscillation_coefficients(dt_s: float) -> np.ndarray:
    """(OSC_N_BANDS, 5) b0, b1, b2, a1, a2 of the detector's band-pass biquads at loop period dt_s."""
    out = np.zeros((OSC_N_BANDS, 5))
    for j, f in enumerate(OSC_BANDS_HZ):
        w0 = 2.0 * math.pi * min(f * dt_s, 0.45)
        alpha = math.sin(w0) / (2.0 * OSC_Q)
        a0 = 1.0 + alpha
        out[j] = (alpha / a0, 0.0, -alpha / a0, -2.0 * math.cos(w0) / a0, (1.0 - alpha) / a0)
    return out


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
    pressure_sensor_max_pa: float = 250e5,
    stuck_velocity_m_s: float = 0.002,
    link_timeout_s: float = 0.0,
    oscillation_floor_v: float = 0.5,
    oscillation_ratio: float = 4.0,
    oscillation_hold_s: float = 0.25,
    oscillation_kff_v_s_m: float = 30.0,
    oscillation_tau_s: float = 0.1,
    dt_s: float = 1.0 / LOOP_RATE_HZ,
) -> np.ndarray:
    """Build the limits vector (L_SIZE,); raises ValueError with the reason on nonsense values.

    Defaults: a 250 bar pressure transducer [RIG-DEFAULTS], a +/-10 V valve counted as
    saturated from 9.9 V, 0.25 s of continuous saturation allowed, 0.5 s fade, stuck after
    0.2 s of bit-identical position while the reference travelled at least 0.4 mm (2 mm/s on
    average; with 1 um sensor resolution a live sensor changes hundreds of counts).
    Oscillation detector: 0.5 V band rms not explained by the reference (4 x its band rms, the
    reference velocity at 30 V s/m: 10 V over the 0.35 m/s a D661 moves the 80/56 cylinder at)
    for 0.25 s trips; power averaged over 0.1 s; `oscillation_floor_v` 0 disables; dt_s is the
    loop period the band filters are designed for.
    """
    positive = {
        "stroke_m": stroke_m,
        "following_error_m": following_error_m,
        "pressure_max_pa": pressure_max_pa,
        "u_sat_v": u_sat_v,
        "saturation_max_s": saturation_max_s,
        "fade_s": fade_s,
        "stuck_s": stuck_s,
        "pressure_sensor_max_pa": pressure_sensor_max_pa,
        "stuck_velocity_m_s": stuck_velocity_m_s,
        "oscillation_ratio": oscillation_ratio,
        "oscillation_hold_s": oscillation_hold_s,
        "oscillation_kff_v_s_m": oscillation_kff_v_s_m,
        "oscillation_tau_s": oscillation_tau_s,
        "dt_s": dt_s,
    }
    for name, value in positive.items():
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    for name, value in {
        "margin_m": margin_m,
        "sensor_range_m": sensor_range_m,
        "link_timeout_s": link_timeout_s,
        "oscillation_floor_v": oscillation_floor_v,
    }.items():
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    if 2.0 * margin_m >= stroke_m:
        raise ValueError(f"margin_m {margin_m} leaves no usable stroke of {stroke_m} m")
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
    lim[L_P_SENSOR_MAX_PA] = pressure_sensor_max_pa
    lim[L_STUCK_V_M_S] = stuck_velocity_m_s
    lim[L_LINK_TIMEOUT_S] = link_timeout_s
    lim[L_OSC_FLOOR_V] = oscillation_floor_v
    lim[L_OSC_RATIO] = oscillation_ratio
    lim[L_OSC_HOLD_S] = oscillation_hold_s
    lim[L_OSC_KFF_V_S_M] = oscillation_kff_v_s_m
    lim[L_OSC_W] = 1.0 - math.exp(-dt_s / oscillation_tau_s)
    lim[L_OSC_BAND_HZ : L_OSC_BAND_HZ + OSC_N_BANDS] = OSC_BANDS_HZ
    lim[L_OSC_COEF : L_OSC_COEF + 5 * OSC_N_BANDS] = oscillation_coefficients(dt_s).ravel()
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


# inlined: called with literal codes, flags and channels, numba would compile (and cache) one copy per
# combination (13 in the supervisor) instead of splicing these few lines into their callers
@njit(cache=True, inline="always")
def _latch(
    state: np.ndarray, code: int, actuator: int, t: float, value: float, fade: bool, channel: int
) -> None:
    """Latch the first trip; a later null cause during a running fade escalates it to a null."""
    if state[S_TRIP_CODE] != TRIP_NONE:
        if not fade and state[S_MODE] == MODE_FADING:
            state[S_MODE] = MODE_NULLED
            state[S_ESC_CODE] = code
            state[S_ESC_ACTUATOR] = actuator
            state[S_ESC_T] = t
            state[S_ESC_VALUE] = value
            state[S_ESC_CHANNEL] = channel
        return
    state[S_TRIP_CODE] = code
    state[S_TRIP_ACTUATOR] = actuator
    state[S_TRIP_T] = t
    state[S_TRIP_VALUE] = value
    state[S_TRIP_CHANNEL] = channel
    if fade:
        state[S_MODE] = MODE_FADING
        state[S_FADE_T0] = t
    else:
        state[S_MODE] = MODE_NULLED


@njit(cache=True, inline="always")
def shape_reference(
    state: np.ndarray, limits: np.ndarray, t: float, hold_m: np.ndarray, ref: np.ndarray
) -> None:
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


@njit(cache=True, inline="always")
def _check_feedback(
    state: np.ndarray, limits: np.ndarray, t: float, i: int, ref: np.ndarray, meas: np.ndarray
) -> None:
    """Feedback sanity, position limits and the stuck detector for actuator i (all null trips)."""
    x = meas[i, 0]
    for c in range(3):
        if not np.isfinite(meas[i, c]):
            _latch(state, TRIP_FEEDBACK_NAN, i, t, meas[i, c], False, c)
            state[S_STUCK_T0 + i] = t
            return
    x_range = limits[L_X_RANGE_M]
    if x < -x_range or x > limits[L_STROKE_M] + x_range:
        _latch(state, TRIP_FEEDBACK_RANGE, i, t, x, False, CH_POSITION)
    else:
        p_lo = PRESSURE_SENSOR_LOW_FRACTION * limits[L_P_SENSOR_MAX_PA]
        p_hi = PRESSURE_SENSOR_HIGH_FRACTION * limits[L_P_SENSOR_MAX_PA]
        for c in range(1, 3):
            p = meas[i, c]
            if p < p_lo or p > p_hi:
                _latch(state, TRIP_FEEDBACK_RANGE, i, t, p, False, c)
                break
        if x < limits[L_X_MIN_M] or x > limits[L_X_MAX_M]:
            _latch(state, TRIP_POSITION_LIMIT, i, t, x, False, CH_POSITION)
    # stuck: a bit-identical reading for L_STUCK_S while the (shaped) reference travelled at least
    # L_STUCK_V_M_S * L_STUCK_S (path length, so an oscillating reference counts as moving)
    step = abs(ref[i, 0] - state[S_LAST_REF_X + i])
    if x == state[S_LAST_X + i]:
        if np.isfinite(step):
            state[S_STUCK_TRAVEL + i] += step
        if (
            t - state[S_STUCK_T0 + i] >= limits[L_STUCK_S] - T_EPS_S
            and state[S_STUCK_TRAVEL + i] >= limits[L_STUCK_V_M_S] * limits[L_STUCK_S]
        ):
            _latch(state, TRIP_FEEDBACK_STUCK, i, t, x, False, CH_POSITION)
    else:
        state[S_STUCK_T0 + i] = t
        state[S_STUCK_TRAVEL + i] = 0.0
    state[S_LAST_X + i] = x
    state[S_LAST_REF_X + i] = ref[i, 0]


@njit(cache=True, inline="always")
def _check_tracking(
    state: np.ndarray, limits: np.ndarray, t: float, i: int, ref: np.ndarray, meas: np.ndarray, u: np.ndarray
) -> None:
    """Command validity, following error, pressure limit and saturation duration for actuator i."""
    if not np.isfinite(u[i]):
        _latch(state, TRIP_COMMAND_INVALID, i, t, u[i], False, CH_COMMAND)
        return
    x = meas[i, 0]
    if np.isfinite(x):
        e = ref[i, 0] - x
        if abs(e) > limits[L_FOLLOW_M]:
            _latch(state, TRIP_FOLLOWING_ERROR, i, t, e, True, CH_ERROR)
    p_a, p_b = meas[i, 1], meas[i, 2]
    if p_a > limits[L_P_MAX_PA]:
        _latch(state, TRIP_PRESSURE_LIMIT, i, t, p_a, True, CH_P_A)
    elif p_b > limits[L_P_MAX_PA]:
        _latch(state, TRIP_PRESSURE_LIMIT, i, t, p_b, True, CH_P_B)
    if abs(u[i]) >= limits[L_U_SAT_V]:
        if state[S_SAT_T0 + i] < 0.0:
            state[S_SAT_T0 + i] = t
        elif t - state[S_SAT_T0 + i] >= limits[L_SAT_MAX_S] - T_EPS_S:
            _latch(state, TRIP_COMMAND_SATURATION, i, t, t - state[S_SAT_T0 + i], True, CH_DURATION)
    else:
        state[S_SAT_T0 + i] = -1.0


@njit(cache=True, inline="always")
def _check_oscillation(
    state: np.ndarray, limits: np.ndarray, t: float, i: int, ref: np.ndarray, u: np.ndarray
) -> None:
    """Limit-cycle detector for actuator i: command band power the reference does not explain."""
    floor = limits[L_OSC_FLOOR_V]
    if floor <= 0.0 or not np.isfinite(u[i]):
        return
    ratio2 = limits[L_OSC_RATIO] * limits[L_OSC_RATIO]
    floor2 = floor * floor
    ur = limits[L_OSC_KFF_V_S_M] * ref[i, 1]
    ui = u[i]
    w = limits[L_OSC_W]
    worst = 0.0
    worst_j = -1
    base = S_OSC_BANDS + i * OSC_N_BANDS * OSC_BAND_STATE
    for j in range(OSC_N_BANDS):
        c = L_OSC_COEF + 5 * j
        b0, b2, a1, a2 = limits[c], limits[c + 2], limits[c + 3], limits[c + 4]
        o = base + j * OSC_BAND_STATE
        # direct form II transposed, b1 = 0 for the band-pass
        yu = b0 * ui + state[o]
        state[o] = state[o + 1] - a1 * yu
        state[o + 1] = b2 * ui - a2 * yu
        yr = b0 * ur + state[o + 2]
        state[o + 2] = state[o + 3] - a1 * yr
        state[o + 3] = b2 * ur - a2 * yr
        state[o + 4] += w * (yu * yu - state[o + 4])
        state[o + 5] += w * (yr * yr - state[o + 5])
        pu = state[o + 4]
        if pu > floor2 and pu > ratio2 * state[o + 5] and pu > worst:
            worst = pu
            worst_j = j
    if worst_j < 0:
        state[S_OSC_T0 + i] = -1.0
        return
    if state[S_OSC_T0 + i] < 0.0:
        state[S_OSC_T0 + i] = t
    elif t - state[S_OSC_T0 + i] >= limits[L_OSC_HOLD_S] - T_EPS_S:
        if state[S_TRIP_CODE] == TRIP_NONE:
            state[S_OSC_HZ] = limits[L_OSC_BAND_HZ + worst_j]
        _latch(state, TRIP_OSCILLATION, i, t, math.sqrt(worst), True, CH_COMMAND)


@njit(cache=True, inline="always")
def check_and_limit(
    state: np.ndarray, limits: np.ndarray, t: float, ref: np.ndarray, meas: np.ndarray, u: np.ndarray
) -> int:
    """Run every detector on this tick; latch the first trip; null `u` (2,) in place if needed.

    state : (S_SIZE,) supervisor state, updated in place
    limits : (L_SIZE,) limits vector from `make_limits`
    t : tick time [s]
    ref : (2, 4) the reference used this tick (after `shape_reference`) [m, m/s, m/s^2, m/s^3]
    meas : (2, 3) measured x [m], p_A [Pa], p_B [Pa] per actuator
    u : (2,) controller output [V], set to 0 V in place when the supervisor nulls the valves

    Returns the latched trip code (0 while none).
    """
    request = int(state[S_REQUEST])
    if request != TRIP_NONE:
        _latch(state, request, -1, t, 0.0, request != TRIP_LINK_WATCHDOG, CH_NONE)
    timeout = limits[L_LINK_TIMEOUT_S]
    if timeout > 0.0 and state[S_LINK_T] >= 0.0 and t - state[S_LINK_T] > timeout + T_EPS_S:
        _latch(state, TRIP_LINK_WATCHDOG, -1, t, t - state[S_LINK_T], False, CH_DURATION)
    for i in range(2):
        _check_feedback(state, limits, t, i, ref, meas)
    for i in range(2):
        _check_tracking(state, limits, t, i, ref, meas, u)
    for i in range(2):
        _check_oscillation(state, limits, t, i, ref, u)
    if state[S_MODE] == MODE_NULLED or state[S_MODE] == MODE_FADED:
        u[0] = 0.0
        u[1] = 0.0
    return int(state[S_TRIP_CODE])
