"""Per-tick detectors of rig_worker.safety.runtime: each trip, both actuators, latching, escalation,
compared with a slow, obvious pure-Python supervisor written from the docstring's table."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig_worker.safety import runtime as rt

STROKE = 0.125
MID = 0.0625


def limits(**kw: float) -> np.ndarray:
    base = dict(stroke_m=STROKE, margin_m=0.005, following_error_m=0.01, pressure_max_pa=200e5)
    base.update(kw)
    return rt.make_limits(**base)


def calm(ref_v: float = 0.0, t: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ref = np.zeros((2, 4))
    ref[:, 0] = MID + ref_v * t
    ref[:, 1] = ref_v
    meas = np.zeros((2, 3))
    meas[:, 0] = MID
    meas[:, 1:] = 60e5
    u = np.array([1.0, -1.0])
    return ref, meas, u


# ---------------------------------------------------------------------------------------------
# oracle: the same rules, one tick at a time, in plain Python (dict state)
class Oracle:
    def __init__(self, lim: np.ndarray) -> None:
        self.L = lim
        self.trip = None  # (code, actuator, t, value)
        self.mode = "run"
        self.esc = None
        self.sat_t0 = [None, None]
        self.last_x = [math.nan, math.nan]
        self.stuck_t0 = [0.0, 0.0]
        self.travel = [0.0, 0.0]
        self.last_ref = [math.nan, math.nan]
        self.request = 0

    def latch(self, code: int, act: int, t: float, value: float) -> None:
        fade = code in rt.FADE_TRIPS
        if self.trip is not None:
            if not fade and self.mode == "fading":
                self.mode = "nulled"
                self.esc = (code, act, t, value)
            return
        self.trip = (code, act, t, value)
        self.mode = "fading" if fade else "nulled"

    def tick(self, t: float, ref: np.ndarray, meas: np.ndarray, u: np.ndarray) -> np.ndarray:
        L = self.L
        u = u.copy()
        if self.request:
            self.latch(self.request, -1, t, 0.0)
        for i in range(2):
            x, pa, pb = meas[i]
            if not all(math.isfinite(v) for v in (x, pa, pb)):
                bad = next(v for v in (x, pa, pb) if not math.isfinite(v))
                self.latch(rt.TRIP_FEEDBACK_NAN, i, t, bad)
                self.stuck_t0[i] = t
                continue
            fs = L[rt.L_P_SENSOR_MAX_PA]
            if not (-L[rt.L_X_RANGE_M] <= x <= STROKE + L[rt.L_X_RANGE_M]):
                self.latch(rt.TRIP_FEEDBACK_RANGE, i, t, x)
            else:
                for p in (pa, pb):
                    if not (-0.05 * fs <= p <= 1.05 * fs):
                        self.latch(rt.TRIP_FEEDBACK_RANGE, i, t, p)
                        break
                if not (L[rt.L_X_MIN_M] <= x <= L[rt.L_X_MAX_M]):
                    self.latch(rt.TRIP_POSITION_LIMIT, i, t, x)
            step = abs(ref[i, 0] - self.last_ref[i])
            if x == self.last_x[i]:
                if math.isfinite(step):
                    self.travel[i] += step
                if (
                    t - self.stuck_t0[i] >= L[rt.L_STUCK_S] - rt.T_EPS_S
                    and self.travel[i] >= L[rt.L_STUCK_V_M_S] * L[rt.L_STUCK_S]
                ):
                    self.latch(rt.TRIP_FEEDBACK_STUCK, i, t, x)
            else:
                self.stuck_t0[i] = t
                self.travel[i] = 0.0
            self.last_x[i] = x
            self.last_ref[i] = ref[i, 0]
        for i in range(2):
            if not math.isfinite(u[i]):
                self.latch(rt.TRIP_COMMAND_INVALID, i, t, u[i])
                continue
            x, pa, pb = meas[i]
            if math.isfinite(x) and abs(ref[i, 0] - x) > L[rt.L_FOLLOW_M]:
                self.latch(rt.TRIP_FOLLOWING_ERROR, i, t, ref[i, 0] - x)
            if pa > L[rt.L_P_MAX_PA]:
                self.latch(rt.TRIP_PRESSURE_LIMIT, i, t, pa)
            elif pb > L[rt.L_P_MAX_PA]:
                self.latch(rt.TRIP_PRESSURE_LIMIT, i, t, pb)
            if abs(u[i]) >= L[rt.L_U_SAT_V]:
                if self.sat_t0[i] is None:
                    self.sat_t0[i] = t
                elif t - self.sat_t0[i] >= L[rt.L_SAT_MAX_S] - rt.T_EPS_S:
                    self.latch(rt.TRIP_COMMAND_SATURATION, i, t, t - self.sat_t0[i])
            else:
                self.sat_t0[i] = None
        if self.mode == "nulled":
            u[:] = 0.0
        return u


def run_both(
    lim: np.ndarray,
    ticks: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]],
    request_at: int | None = None,
):
    state = rt.new_state()
    oracle = Oracle(lim)
    for k, (t, ref, meas, u) in enumerate(ticks):
        if request_at is not None and k == request_at:
            state[rt.S_REQUEST] = rt.TRIP_OPERATOR_ABORT
            oracle.request = rt.TRIP_OPERATOR_ABORT
        u_kernel = u.copy()
        rt.check_and_limit(state, lim, t, ref.copy(), meas.copy(), u_kernel)
        u_oracle = oracle.tick(t, ref, meas, u)
        np.testing.assert_array_equal(u_kernel, u_oracle)
    return state, oracle


# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("actuator", [0, 1])
@pytest.mark.parametrize(
    ("name", "code", "fade"),
    [
        ("position_high", rt.TRIP_POSITION_LIMIT, False),
        ("position_low", rt.TRIP_POSITION_LIMIT, False),
        ("following", rt.TRIP_FOLLOWING_ERROR, True),
        ("pressure_a", rt.TRIP_PRESSURE_LIMIT, True),
        ("pressure_b", rt.TRIP_PRESSURE_LIMIT, True),
        ("nan_x", rt.TRIP_FEEDBACK_NAN, False),
        ("nan_p", rt.TRIP_FEEDBACK_NAN, False),
        ("range_x", rt.TRIP_FEEDBACK_RANGE, False),
        ("range_p", rt.TRIP_FEEDBACK_RANGE, False),
        ("command_nan", rt.TRIP_COMMAND_INVALID, False),
    ],
)
def test_single_tick_detectors_trip_latch_and_react(actuator: int, name: str, code: int, fade: bool) -> None:
    lim = limits()
    state = rt.new_state()
    ref, meas, u = calm()
    assert rt.check_and_limit(state, lim, 0.0, ref, meas, u) == rt.TRIP_NONE
    np.testing.assert_array_equal(u, [1.0, -1.0])
    value = {
        "position_high": ("x", STROKE - 0.004),
        "position_low": ("x", 0.004),
        "following": ("x", MID + 0.0101),
        "pressure_a": ("pa", 201e5),
        "pressure_b": ("pb", 201e5),
        "nan_x": ("x", math.nan),
        "nan_p": ("pb", math.nan),
        "range_x": ("x", STROKE + 0.02),
        "range_p": ("pa", 300e5),
        "command_nan": ("u", math.nan),
    }[name]
    channel, v = value
    if name == "following":  # keep the measurement inside the position limits; move the reference
        ref[actuator, 0] = MID + 0.0101
    elif channel == "u":
        u[actuator] = v
    else:
        meas[actuator, {"x": 0, "pa": 1, "pb": 2}[channel]] = v
    got = rt.check_and_limit(state, lim, 0.001, ref, meas, u)
    assert got == code
    assert state[rt.S_TRIP_ACTUATOR] == actuator
    assert state[rt.S_TRIP_T] == 0.001
    if math.isfinite(v) and name != "following":
        assert state[rt.S_TRIP_VALUE] == v
    if fade:
        assert state[rt.S_MODE] == rt.MODE_FADING
        assert state[rt.S_FADE_T0] == 0.001
        assert u[1 - actuator] != 0.0  # control stays closed while fading
    else:
        assert state[rt.S_MODE] == rt.MODE_NULLED
        np.testing.assert_array_equal(u, [0.0, 0.0])  # nulled within the same tick
    # latched: the cause goes away, the trip stays, nothing overwrites it
    ref2, meas2, u2 = calm()
    assert rt.check_and_limit(state, lim, 0.002, ref2, meas2, u2) == code
    assert state[rt.S_TRIP_T] == 0.001


@pytest.mark.parametrize("actuator", [0, 1])
def test_saturation_trips_after_its_duration_only(actuator: int) -> None:
    lim = limits(saturation_max_s=0.05)
    state = rt.new_state()
    dt = 0.001
    ref, meas, u = calm()
    for k in range(200):
        u = np.array([0.5, 0.5])
        u[actuator] = 10.0 if k >= 10 else 0.5
        code = rt.check_and_limit(state, lim, k * dt, ref, meas, u)
        if code:
            break
    assert code == rt.TRIP_COMMAND_SATURATION
    assert state[rt.S_TRIP_ACTUATOR] == actuator
    assert state[rt.S_TRIP_T] == pytest.approx(0.060, abs=1e-12)  # 10 ms + 50 ms
    assert state[rt.S_TRIP_VALUE] == pytest.approx(0.05, abs=1e-12)
    assert state[rt.S_MODE] == rt.MODE_FADING


def test_saturation_timer_restarts_when_the_command_leaves_saturation() -> None:
    # a 24 Hz 10 V pulse train is an oscillation too: that detector is off for this one
    lim = limits(saturation_max_s=0.05, oscillation_floor_v=0.0)
    state = rt.new_state()
    ref, meas, _ = calm()
    for k in range(300):  # saturated 40 ms, free 1 ms, repeatedly: never 50 ms in a row
        u = np.array([10.0 if k % 41 != 40 else 0.0, 0.0])
        assert rt.check_and_limit(state, lim, k * 0.001, ref, meas, u) == rt.TRIP_NONE


@pytest.mark.parametrize("actuator", [0, 1])
def test_stuck_feedback_trips_only_while_the_reference_moves(actuator: int) -> None:
    lim = limits(stuck_s=0.1)
    state = rt.new_state()
    # reference at rest: identical readings are fine
    for k in range(300):
        ref, meas, u = calm(ref_v=0.0)
        assert rt.check_and_limit(state, lim, k * 0.001, ref, meas, u) == rt.TRIP_NONE
    # reference moves, the other actuator's reading changes, this one is frozen
    t0 = 0.3
    for k in range(200):
        t = t0 + k * 0.001
        ref, meas, u = calm(ref_v=0.05, t=t - t0)
        meas[1 - actuator, 0] = MID + 1e-5 * k
        code = rt.check_and_limit(state, lim, t, ref, meas, u)
        if code:
            break
    assert code == rt.TRIP_FEEDBACK_STUCK
    assert state[rt.S_TRIP_ACTUATOR] == actuator
    # frozen for > stuck_s already: trips once the reference has travelled 0.002 m/s * 0.1 s = 0.2 mm
    assert state[rt.S_TRIP_T] - t0 == pytest.approx(0.004, abs=1.5e-3)
    assert state[rt.S_MODE] == rt.MODE_NULLED
    np.testing.assert_array_equal(u, 0.0)


@pytest.mark.parametrize("code", [rt.TRIP_OPERATOR_ABORT, rt.TRIP_STOP_SIGNAL, rt.TRIP_LEASE_LOST])
def test_requests_fade_out_to_hold_and_end_in_faded(code: int) -> None:
    lim = limits(fade_s=0.2)
    state = rt.new_state()
    hold = np.array([MID, MID])
    dt = 0.001
    xs = []
    for k in range(400):
        t = k * dt
        if k == 100:
            state[rt.S_REQUEST] = code
        ref = np.zeros((2, 4))
        ref[:, 0] = MID + 0.02 * np.sin(2 * np.pi * 2.0 * t)
        ref[:, 1] = 0.02 * 2 * np.pi * 2.0 * np.cos(2 * np.pi * 2.0 * t)
        rt.shape_reference(state, lim, t, hold, ref)
        meas = np.zeros((2, 3))
        meas[:, 0] = ref[:, 0]
        meas[:, 1:] = 50e5
        u = np.array([2.0, 2.0])
        rt.check_and_limit(state, lim, t, ref, meas, u)
        xs.append(ref[0, 0])
        if state[rt.S_MODE] == rt.MODE_FADED:
            break
    assert state[rt.S_TRIP_CODE] == code
    assert state[rt.S_TRIP_T] == pytest.approx(0.1)
    assert state[rt.S_MODE] == rt.MODE_FADED
    assert k == pytest.approx(300, abs=1)  # 0.2 s fade
    np.testing.assert_array_equal(u, 0.0)
    assert xs[-1] == pytest.approx(MID, abs=1e-12)
    # the faded reference is smooth: no step larger than the unfaded motion allows
    assert np.max(np.abs(np.diff(xs))) < 0.02 * 2 * np.pi * 2.0 * dt * 3


def test_link_watchdog_request_nulls() -> None:
    lim = limits()
    state = rt.new_state()
    state[rt.S_REQUEST] = rt.TRIP_LINK_WATCHDOG
    ref, meas, u = calm()
    assert rt.check_and_limit(state, lim, 0.0, ref, meas, u) == rt.TRIP_LINK_WATCHDOG
    assert state[rt.S_MODE] == rt.MODE_NULLED
    np.testing.assert_array_equal(u, 0.0)


def test_link_watchdog_timeout_from_last_frame_time() -> None:
    lim = limits(link_timeout_s=0.005)
    state = rt.new_state()
    state[rt.S_LINK_T] = 0.0
    ref, meas, u = calm()
    for k in range(10):
        code = rt.check_and_limit(state, lim, k * 0.001, ref, meas, u)
        if code:
            break
    assert code == rt.TRIP_LINK_WATCHDOG
    assert state[rt.S_TRIP_T] == pytest.approx(0.006)
    assert state[rt.S_MODE] == rt.MODE_NULLED


def test_null_cause_during_a_fade_escalates_to_null_and_keeps_the_first_cause() -> None:
    lim = limits()
    state = rt.new_state()
    ref, meas, u = calm()
    meas[0, 1] = 205e5  # pressure: fade
    rt.check_and_limit(state, lim, 0.0, ref, meas, u)
    assert state[rt.S_MODE] == rt.MODE_FADING
    ref, meas, u = calm()
    meas[1, 0] = math.nan
    rt.check_and_limit(state, lim, 0.001, ref, meas, u)
    assert state[rt.S_MODE] == rt.MODE_NULLED
    assert state[rt.S_TRIP_CODE] == rt.TRIP_PRESSURE_LIMIT
    assert state[rt.S_ESC_CODE] == rt.TRIP_FEEDBACK_NAN
    assert state[rt.S_ESC_ACTUATOR] == 1
    np.testing.assert_array_equal(u, 0.0)


def test_make_limits_refuses_nonsense() -> None:
    with pytest.raises(ValueError, match="following_error_m"):
        limits(following_error_m=-1.0)
    with pytest.raises(ValueError, match="margin_m"):
        limits(margin_m=0.07)
    with pytest.raises(ValueError, match="fade_s"):
        limits(fade_s=math.nan)


# ---------------------------------------------------------------------------------------------
_value = st.floats(min_value=-0.02, max_value=0.15, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(
    xs=st.lists(st.tuples(_value, _value), min_size=5, max_size=60),
    ps=st.lists(st.tuples(st.floats(-20e5, 270e5), st.floats(-20e5, 270e5)), min_size=5, max_size=60),
    us=st.lists(st.tuples(st.floats(-10.0, 10.0), st.floats(-10.0, 10.0)), min_size=5, max_size=60),
    nan_at=st.one_of(st.none(), st.integers(0, 59)),
    request_at=st.one_of(st.none(), st.integers(0, 59)),
    moving=st.booleans(),
)
def test_kernel_matches_the_python_oracle(xs, ps, us, nan_at, request_at, moving) -> None:
    lim = limits(saturation_max_s=0.003, stuck_s=0.002, following_error_m=0.03)
    n = min(len(xs), len(ps), len(us))
    ticks = []
    for k in range(n):
        ref = np.zeros((2, 4))
        ref[:, 1] = 0.01 if moving else 0.0
        ref[:, 0] = MID + ref[:, 1] * k * 0.001
        meas = np.array([[xs[k][0], ps[k][0], ps[k][1]], [xs[k][1], ps[k][1], ps[k][0]]])
        if k % 3 == 0 and k > 0:  # repeat the previous reading to exercise the stuck detector
            meas[:, 0] = ticks[-1][2][:, 0]
        if nan_at is not None and k == nan_at:
            meas[k % 2, k % 3] = math.nan
        ticks.append((k * 0.001, ref, meas, np.array(us[k])))
    state, oracle = run_both(lim, ticks, request_at)
    if oracle.trip is None:
        assert state[rt.S_TRIP_CODE] == 0
    else:
        code, act, t, value = oracle.trip
        assert state[rt.S_TRIP_CODE] == code
        assert state[rt.S_TRIP_ACTUATOR] == act
        assert state[rt.S_TRIP_T] == t
        if math.isfinite(value):
            assert state[rt.S_TRIP_VALUE] == pytest.approx(value)
    assert int(state[rt.S_ESC_CODE]) == (oracle.esc[0] if oracle.esc else 0)
    assert {"run": 0, "fading": 1, "nulled": 2}[oracle.mode] == state[rt.S_MODE]
