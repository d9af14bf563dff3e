"""Trip records, the reset rule (refused while the cause persists), and pre-flight refusals."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from rig_worker.safety import runtime as rt
from rig_worker.safety.preflight import Envelope, Readiness, run_preflight
from rig_worker.safety.trips import ResetRefused, reset, trip_record, trip_records
from roadlab_core.wire.reference_samples import ReferenceSamples

MID = 0.0625


def _lim() -> np.ndarray:
    return rt.make_limits(stroke_m=0.125, margin_m=0.005, following_error_m=0.01, pressure_max_pa=200e5)


def _calm() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ref = np.zeros((2, 4))
    ref[:, 0] = MID
    meas = np.zeros((2, 3))
    meas[:, 0] = MID
    meas[:, 1:] = 60e5
    return ref, meas, np.zeros(2)


def test_trip_record_names_the_cause_with_units() -> None:
    lim, state = _lim(), rt.new_state()
    ref, meas, u = _calm()
    meas[1, 2] = 212e5
    rt.check_and_limit(state, lim, 1.234, ref, meas, u)
    rec = trip_record(state, lim)
    assert rec is not None
    assert rec["name"] == "pressure_limit"
    assert rec["actuator"] == 1 and rec["actuator_name"] == "rear"
    assert rec["t_s"] == 1.234 and rec["value"] == 212e5 and rec["unit"] == "Pa" and rec["channel"] == "p_B"
    assert "212.00 bar" in rec["message"] and "200.00 bar" in rec["message"] and "fading" in rec["message"]
    assert trip_record(rt.new_state()) is None


def test_nan_value_is_json_safe_and_escalation_listed() -> None:
    lim, state = _lim(), rt.new_state()
    ref, meas, u = _calm()
    state[rt.S_REQUEST] = rt.TRIP_OPERATOR_ABORT
    rt.check_and_limit(state, lim, 0.5, ref, meas, u)
    meas[0, 0] = math.nan
    rt.check_and_limit(state, lim, 0.501, ref, meas, u)
    events = trip_records(state, lim)
    assert [e["name"] for e in events] == ["operator_abort", "feedback_nan"]
    assert events[0]["actuator"] is None
    assert events[1]["value"] is None and events[1]["actuator_name"] == "front"
    assert "escalated" in events[1]["message"]


def test_reset_refused_while_the_cause_persists_then_allowed() -> None:
    lim, state = _lim(), rt.new_state()
    ref, meas, u = _calm()
    meas[0, 0] = 0.122  # beyond the 120 mm limit
    rt.check_and_limit(state, lim, 0.0, ref, meas, u)
    assert state[rt.S_TRIP_CODE] == rt.TRIP_POSITION_LIMIT
    with pytest.raises(ResetRefused, match="front position 122.000 mm outside the position limits"):
        reset(state, lim, meas)
    assert state[rt.S_TRIP_CODE] == rt.TRIP_POSITION_LIMIT  # still latched
    _, ok, _ = _calm()
    reset(state, lim, ok)
    assert state[rt.S_TRIP_CODE] == 0 and state[rt.S_MODE] == rt.MODE_RUN


def test_reset_of_stuck_sensor_needs_a_changed_reading_and_requests_cleared() -> None:
    lim = rt.make_limits(
        stroke_m=0.125, margin_m=0.005, following_error_m=0.01, pressure_max_pa=200e5, stuck_s=0.01
    )
    state = rt.new_state()
    for k in range(30):
        ref, meas, u = _calm()
        ref[:, 1] = 0.05
        ref[:, 0] += 0.05 * k * 0.001
        meas[0, 0] = MID + 1e-5 * k
        rt.check_and_limit(state, lim, k * 0.001, ref, meas, u)
    assert state[rt.S_TRIP_CODE] == rt.TRIP_FEEDBACK_STUCK and state[rt.S_TRIP_ACTUATOR] == 1
    _, same, _ = _calm()
    with pytest.raises(ResetRefused, match="rear position still reads exactly"):
        reset(state, lim, same)
    moved = same.copy()
    moved[1, 0] += 1e-6
    state[rt.S_REQUEST] = rt.TRIP_STOP_SIGNAL
    with pytest.raises(ResetRefused, match="request stop_signal still pending"):
        reset(state, lim, moved)
    state[rt.S_REQUEST] = 0
    reset(state, lim, moved)
    assert state[rt.S_TRIP_CODE] == 0


# ---- pre-flight ------------------------------------------------------------------------------
def _reference(
    duration_s: float = 2.0, amp_m: float = 0.01, f_hz: float = 2.0, fades: bool = True
) -> ReferenceSamples:
    t = np.arange(int(duration_s * 1000) + 1) / 1000.0
    w = 2 * np.pi * f_hz
    # a sine with a C^3 window (sin^4) so it starts and ends at rest, derivatives by the product rule
    # numerically (np.gradient) is fine for a pre-flight oracle; exact ones are not needed here
    env = np.sin(np.pi * t / duration_s) ** 4 if fades else np.ones_like(t)
    x = amp_m * env * np.sin(w * t)
    x = MID + np.stack([x, 0.8 * x], axis=1)
    v = np.gradient(x, t, axis=0)
    a = np.gradient(v, t, axis=0)
    j = np.gradient(a, t, axis=0)
    if fades:
        v[[0, -1]] = 0.0
        a[[0, -1]] = 0.0
    return ReferenceSamples(t, x, v, a, j)


ENV = Envelope(
    stroke_m=0.125, mid_stroke_m=MID, stroke_margin_m=0.005, max_velocity_m_s=0.3, max_acceleration_m_s2=40.0
)
READY = Readiness(True, "simulated rig ready")


def _meas_at_start(ref: ReferenceSamples) -> np.ndarray:
    m = np.zeros((2, 3))
    m[:, 0] = ref.x_m[0]
    return m


def test_preflight_accepts_a_safe_reference() -> None:
    ref = _reference()
    report = run_preflight(ref, ENV, READY, _meas_at_start(ref))
    assert report.ok, report.reason
    assert {c.name for c in report.checks} >= {
        "finite",
        "stroke",
        "velocity",
        "acceleration",
        "fades",
        "rig_ready",
        "initial_position",
    }


@pytest.mark.parametrize(
    ("mutate", "expected"),
    [
        (
            lambda r: ReferenceSamples(
                r.t_s, np.where(np.arange(r.n)[:, None] == 5, np.nan, r.x_m), r.v_m_s, r.a_m_s2, r.j_m_s3
            ),
            "finite",
        ),
        (
            lambda r: ReferenceSamples(r.t_s, r.x_m + 0.0575, r.v_m_s, r.a_m_s2, r.j_m_s3),
            "stroke: front reaches",
        ),
        (lambda r: _reference(amp_m=0.03, f_hz=3.0), "velocity"),
        (lambda r: _reference(amp_m=0.01, f_hz=12.0), "acceleration"),
        (lambda r: _reference(fades=False), "fades: missing fade-in/out"),
        (
            lambda r: ReferenceSamples(r.t_s, r.x_m * 1000.0 / 1000.0, r.v_m_s * 1000.0, r.a_m_s2, r.j_m_s3),
            "derivatives",
        ),
        (lambda r: ReferenceSamples(r.t_s * 2.0, r.x_m, r.v_m_s, r.a_m_s2, r.j_m_s3), "loop_rate"),
    ],
)
def test_preflight_refuses_with_the_reason(mutate, expected: str) -> None:
    ref = mutate(_reference())
    report = run_preflight(ref, ENV, READY, _meas_at_start(_reference()))
    assert not report.ok
    assert expected in report.reason


def test_preflight_refuses_an_unready_rig_and_a_jump_at_enable() -> None:
    ref = _reference()
    report = run_preflight(ref, ENV, Readiness(False, "hydraulics off"), _meas_at_start(ref))
    assert not report.ok and "rig_ready: hydraulics off" in report.reason
    far = _meas_at_start(ref)
    far[1, 0] += 0.005
    report = run_preflight(ref, ENV, READY, far)
    assert (
        not report.ok
        and "initial_position: rear at" in report.reason
        and "enabling would jump" in report.reason
    )


def test_reference_npz_parsing_refuses_malformed_files() -> None:
    with pytest.raises(ValueError, match="not a valid reference"):
        ReferenceSamples.from_npz_bytes(b"garbage")
    buf = io.BytesIO()
    np.savez(
        buf,
        t_s=np.arange(3.0),
        x_m=np.zeros((3, 1)),
        v_m_s=np.zeros((3, 2)),
        a_m_s2=np.zeros((3, 2)),
        j_m_s3=np.zeros((3, 2)),
    )
    with pytest.raises(ValueError, match=r"x_m must have shape \(3, 2\)"):
        ReferenceSamples.from_npz_bytes(buf.getvalue())
