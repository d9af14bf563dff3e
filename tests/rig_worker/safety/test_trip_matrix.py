"""Trip matrix on the simulated rig: every detector, on both actuators, injected by sensor faults or
tightened limits. Each case: a trip, at exactly the first tick the condition holds in an untripped
run with the same noise (the oracle), the command at null in that same tick (null trips) or the
reference fading from the next tick on (fade trips), the trip latched and listed in trip_records."""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np
import pytest

from rig_worker.backends.base import RunSpec
from rig_worker.backends.sim import SimRigBackend
from rig_worker.safety import runtime as rt
from rig_worker.safety.config import supervisor_limits
from rig_worker.safety.trips import trip_records
from roadlab_core.wire.reference_samples import ReferenceSamples
from tests.rig_worker.rigs import OLD_DEFAULT

MID = 0.0625
# the double-rod rig the adaptive preset was tuned for (on the differential default it limit-cycles
# until the controllers are re-derived, and the oscillation trip would mask the trip under test)
RIG: dict[str, Any] = {
    "geometry": {"stroke_m": 0.125, "mid_stroke_m": MID},
    "limits": {},
    "plant": dict(OLD_DEFAULT),
}
SEED = 7
FADE_S = 0.1


def _reference(
    actuator: int, duration_s: float = 2.0, amp_m: float = 0.008, f_hz: float = 2.5
) -> ReferenceSamples:
    """Only `actuator` moves (a windowed sine); the other holds mid-stroke. Exact derivatives."""
    t = np.arange(int(duration_s * 1000) + 1) / 1000.0
    w, c = 2 * np.pi * f_hz, np.pi / duration_s
    # x = amp * s^4 * sin(w t), s = sin(c t): derivatives by hand (numerical ones would do as well)
    s, cs = np.sin(c * t), np.cos(c * t)
    g = [
        s**4,
        4 * s**3 * cs * c,
        (12 * s**2 * cs**2 - 4 * s**4) * c**2,
        (24 * s * cs**3 - 40 * s**3 * cs) * c**3,
    ]
    h = [np.sin(w * t), w * np.cos(w * t), -(w**2) * np.sin(w * t), -(w**3) * np.cos(w * t)]
    binom = [[1], [1, 1], [1, 2, 1], [1, 3, 3, 1]]
    d = [amp_m * sum(binom[n][k] * g[k] * h[n - k] for k in range(n + 1)) for n in range(4)]
    out = []
    for n in range(4):
        col = np.zeros((t.size, 2))
        col[:, actuator] = d[n]
        out.append(col + (MID if n == 0 else 0.0))
    return ReferenceSamples(t, *out)


# the pressure case needs a livelier motion than the others to lift one chamber clearly above the other
LIVELY = {"amp_m": 0.01, "f_hz": 4.0}


def _session(
    actuator: int,
    limits: np.ndarray | None = None,
    imperfections: dict[str, Any] | None = None,
    motion: tuple[tuple[str, float], ...] = (),
):
    spec = RunSpec(
        run_id=1,
        reference=_reference(actuator, **dict(motion)),
        rig=RIG,
        controller_kind="adaptive",
        gains={},
        limits=supervisor_limits(RIG, {"fade_s": FADE_S}) if limits is None else limits,
        imperfections={"seed": SEED, **(imperfections or {})},
    )
    return SimRigBackend().open(spec)


def _run(session, chunk: int = 100, request: tuple[int, int] | None = None):
    while not session.done:
        if request is not None and session.tick >= request[0]:
            session.request(request[1])
        session.advance(chunk)
    return session


@cache
def _baseline(actuator: int, motion: tuple[tuple[str, float], ...] = ()):
    s = _run(_session(actuator, motion=motion))
    assert s.state[rt.S_TRIP_CODE] == 0, trip_records(s.state)
    return s.recording()


def _lim(**kw: float) -> np.ndarray:
    return supervisor_limits(RIG, {"fade_s": FADE_S, **kw})


def _first_tick(series: np.ndarray, lim: float, run_ticks: int = 1, inclusive: bool = False) -> int | None:
    """First tick at which `series` has been beyond `lim` for `run_ticks` ticks in a row (None: never)."""
    over = series >= lim if inclusive else series > lim
    run = 0
    for k, v in enumerate(over):
        run = run + 1 if v else 0
        if run == run_ticks:
            return k
    return None


def _pick_threshold(
    target: np.ndarray, other: np.ndarray, run_ticks: int = 1, inclusive: bool = False
) -> tuple[float, int]:
    """The largest threshold the target actuator crosses strictly before the other one does, and that tick.

    Both series come from the untripped baseline; with the same seed the tightened run is
    bit-identical to it until the trip, so the trip must happen exactly there, on the target.
    """
    values = np.unique(target)[::-1]
    for hi, lo in zip(values[:-1], values[1:], strict=True):
        lim = 0.5 * (hi + lo)
        k_target = _first_tick(target, lim, run_ticks, inclusive)
        k_other = _first_tick(other, lim, run_ticks, inclusive)
        if k_target is not None and (k_other is None or k_target < k_other):
            return float(lim), k_target
    raise AssertionError("no threshold trips the target actuator first: the case would not test anything")


def _motion(detector: str) -> tuple[tuple[str, float], ...]:
    return tuple(LIVELY.items()) if detector == "pressure_limit" else ()


def _tightened(actuator: int, detector: str) -> tuple[np.ndarray, int]:
    """A limit the moving actuator crosses first in the baseline, and the oracle tick of the trip."""
    b = _baseline(actuator, _motion(detector))
    other = 1 - actuator
    if detector == "following_error":
        e = np.abs(b.ref_x_m - b.x_m)
        lim, tick = _pick_threshold(e[:, actuator], e[:, other])
        return _lim(following_error_m=lim), tick
    if detector == "pressure_limit":
        p = np.maximum(b.p_a_pa, b.p_b_pa)
        lim, tick = _pick_threshold(p[:, actuator], p[:, other])
        return _lim(pressure_max_pa=lim), tick
    if detector == "command_saturation":  # saturated 5 ticks in a row = saturation_max_s of 4 ms
        u = np.abs(b.u_v)
        lim, tick = _pick_threshold(u[:, actuator], u[:, other], run_ticks=5, inclusive=True)
        return _lim(u_sat_v=lim, saturation_max_s=0.004), tick
    if detector == "position_limit":
        x = b.x_m
        top = x[:, actuator].max()
        x_max = 0.5 * (x[:, other].max() + top)
        margin = 0.125 - x_max
        assert x[:, other].max() < x_max < top and x_max > MID + 0.5e-3
        outside = (x[:, actuator] > x_max) | (x[:, actuator] < margin)  # the margin applies at both ends
        assert not np.any((x[:, other] > x_max) | (x[:, other] < margin))
        k = _first_tick(outside.astype(float), 0.5)
        assert k is not None
        return _lim(stroke_margin_m=margin), k
    raise AssertionError(detector)


def _assert_null_within_the_tick(session, tick: int) -> None:
    rec = session.recording()
    assert session.tick == tick + 1  # the loop ended on the trip tick
    np.testing.assert_array_equal(rec.u_v[tick], [0.0, 0.0])
    assert session.state[rt.S_MODE] == rt.MODE_NULLED


def _assert_fading_from_the_next_tick(
    session, tick: int, actuator: int, reference: ReferenceSamples | None = None
) -> None:
    rec = session.recording()
    raw = (reference or _reference(actuator)).x_m
    hold = raw[0]
    assert rec.ref_x_m[tick, actuator] == raw[tick, actuator]  # the trip tick ran the raw reference
    k1 = tick + 1
    if raw[k1, actuator] != hold[actuator]:  # (a reference still at hold is unchanged by a fade)
        assert rec.ref_x_m[k1, actuator] != raw[k1, actuator]  # the next tick already fades
    # the faded reference is the C^3 blend hold + g (raw - hold), g falling from 1 to 0 over fade_s
    g = (rec.ref_x_m[k1:, actuator] - hold[actuator]) / np.where(
        np.abs(raw[k1 : rec.n, actuator] - hold[actuator]) > 1e-9,
        raw[k1 : rec.n, actuator] - hold[actuator],
        np.nan,
    )
    g = g[np.isfinite(g)]
    assert np.all((g >= -1e-9) & (g <= 1 + 1e-9))
    assert session.state[rt.S_MODE] in (rt.MODE_FADED, rt.MODE_NULLED)
    if session.state[rt.S_MODE] == rt.MODE_FADED:
        assert rec.n - 1 - tick == pytest.approx(FADE_S / 0.001, abs=1)
        np.testing.assert_allclose(rec.ref_x_m[-1], hold, atol=1e-12)
        np.testing.assert_array_equal(rec.u_v[-1], [0.0, 0.0])


@pytest.mark.parametrize("actuator", [0, 1], ids=["front", "rear"])
@pytest.mark.parametrize(
    ("fault", "code", "channel"),
    [
        ("position_nan", rt.TRIP_FEEDBACK_NAN, "x"),
        ("pressure_nan", rt.TRIP_FEEDBACK_NAN, "p_A"),
        ("position_out_of_range", rt.TRIP_FEEDBACK_RANGE, "x"),
        ("pressure_out_of_range", rt.TRIP_FEEDBACK_RANGE, "p_A"),
        ("position_stuck", rt.TRIP_FEEDBACK_STUCK, "x"),
    ],
)
def test_sensor_faults_null_the_valves_in_the_same_tick(
    actuator: int, fault: str, code: int, channel: str
) -> None:
    onset_s = 0.8
    s = _run(
        _session(actuator, imperfections={"fault": fault, "fault_actuator": actuator, "fault_t_s": onset_s})
    )
    assert s.state[rt.S_TRIP_CODE] == code
    assert s.state[rt.S_TRIP_ACTUATOR] == actuator
    tick = int(round(s.state[rt.S_TRIP_T] / 0.001))
    if fault == "position_stuck":  # oracle: the rule applied to the recorded readings and reference
        rec = s.recording()
        onset = int(onset_s * 1000)
        x, xr = rec.x_m[:, actuator], rec.ref_x_m[:, actuator]
        assert np.all(x[onset:] == x[onset - 1])  # frozen at the last good value
        changed = int(np.flatnonzero(np.diff(x[:onset]) != 0)[-1]) + 1  # last tick the reading changed
        need_s, need_m = s.limits[rt.L_STUCK_S], s.limits[rt.L_STUCK_V_M_S] * s.limits[rt.L_STUCK_S]
        travel = np.cumsum(np.abs(np.diff(xr[changed:])))
        k = np.arange(changed + 1, changed + 1 + travel.size)
        expected = int(k[((k - changed) * 0.001 >= need_s - 1e-9) & (travel >= need_m)][0])
        assert tick == expected
        assert s.state[rt.S_TRIP_VALUE] == x[onset - 1]
    else:
        assert tick == int(onset_s * 1000)
    _assert_null_within_the_tick(s, tick)
    (event,) = trip_records(s.state, s.limits)
    assert event["actuator"] == actuator and event["channel"] == channel and event["reaction"] == "null"


@pytest.mark.parametrize("actuator", [0, 1], ids=["front", "rear"])
@pytest.mark.parametrize(
    ("detector", "code", "fade"),
    [
        ("following_error", rt.TRIP_FOLLOWING_ERROR, True),
        ("pressure_limit", rt.TRIP_PRESSURE_LIMIT, True),
        ("command_saturation", rt.TRIP_COMMAND_SATURATION, True),
        ("position_limit", rt.TRIP_POSITION_LIMIT, False),
    ],
)
def test_tightened_limits_trip_at_the_first_violating_tick(
    actuator: int, detector: str, code: int, fade: bool
) -> None:
    limits, oracle_tick = _tightened(actuator, detector)
    s = _run(_session(actuator, limits=limits, motion=_motion(detector)))
    assert s.state[rt.S_TRIP_CODE] == code, trip_records(s.state, s.limits)
    assert s.state[rt.S_TRIP_ACTUATOR] == actuator
    tick = int(round(s.state[rt.S_TRIP_T] / 0.001))
    assert tick == oracle_tick
    if fade:
        _assert_fading_from_the_next_tick(s, tick, actuator, _reference(actuator, **dict(_motion(detector))))
    else:
        _assert_null_within_the_tick(s, tick)
    events = trip_records(s.state, s.limits)
    assert events[0]["name"] == rt.TRIP_NAMES[code] and events[0]["actuator"] == actuator


@pytest.mark.parametrize("code", [rt.TRIP_OPERATOR_ABORT, rt.TRIP_STOP_SIGNAL, rt.TRIP_LEASE_LOST])
@pytest.mark.parametrize("actuator", [0, 1], ids=["front", "rear"])
def test_requests_between_chunks_fade_out_within_one_cycle(code: int, actuator: int) -> None:
    s = _run(_session(actuator), chunk=100, request=(900, code))
    assert s.state[rt.S_TRIP_CODE] == code
    assert s.state[rt.S_TRIP_T] == pytest.approx(0.9)  # the first tick after the request
    _assert_fading_from_the_next_tick(s, 900, actuator)
    assert s.state[rt.S_MODE] == rt.MODE_FADED


def test_link_watchdog_nulls_when_frames_stop() -> None:
    s = _session(0, limits=_lim(link_timeout_s=0.01))
    s.advance(500)
    s.state[rt.S_LINK_T] = s.tick * 0.001 - 0.001  # last fresh frame: the previous tick, then none
    _run(s)
    assert s.state[rt.S_TRIP_CODE] == rt.TRIP_LINK_WATCHDOG
    tick = int(round(s.state[rt.S_TRIP_T] / 0.001))
    assert tick == 500 + 10
    _assert_null_within_the_tick(s, tick)
