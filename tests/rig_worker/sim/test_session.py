"""Closed loop: tracking, chunked == one-shot, supervisor trips null the valves, unstable cases reported, recording."""

from __future__ import annotations

import dataclasses
import json
from types import SimpleNamespace

import numpy as np
import pytest

from rig_worker.controllers.presets import PAPER_GAINS, preset
from rig_worker.plant.params import PlantParams
from rig_worker.safety import runtime as rt
from rig_worker.sim.session import SimulatedRigSession, simulate
from rig_worker.simulate_cli import result_report
from roadlab_core.signal.tracking import recording_metrics
from tests.rig_worker.rigs import old_rig
from tests.rig_worker.sim.refs import multisine


@pytest.mark.parametrize(
    ("name", "rig"),
    [
        ("pid", PlantParams(double_rod=False)),
        ("pid", old_rig()),
        # the backstepping presets were derived and tuned for the double-rod cylinder
        ("backstepping", old_rig()),
        ("adaptive", old_rig()),
    ],
    ids=["pid-differential", "pid-double-rod", "backstepping-double-rod", "adaptive-double-rod"],
)
def test_controllers_track_a_multisine(name: str, rig: PlantParams) -> None:
    ref = multisine(duration_s=3.0)
    res = simulate(ref, rig, preset(name), seed=1)
    assert res.status == "completed", res.reason
    m = recording_metrics(res.recording)
    for a in ("front", "rear"):
        assert m[a].relative_rmse < 0.15, (name, a, m[a])


def test_chunked_run_is_bit_identical_to_one_shot() -> None:
    ref = multisine(duration_s=1.0)
    one = simulate(ref, PlantParams(), preset("adaptive"), seed=5)
    s = SimulatedRigSession(ref, PlantParams(), preset("adaptive"), seed=5)
    while not s.finished:
        s.advance(97)
    chunked = s.result()
    np.testing.assert_array_equal(one.recording.x_m, chunked.recording.x_m)
    np.testing.assert_array_equal(one.recording.u_v, chunked.recording.u_v)
    np.testing.assert_array_equal(one.recording.theta, chunked.recording.theta)


def test_position_limit_trip_nulls_the_command_and_ends_the_run() -> None:
    ref = multisine(duration_s=2.0, amplitude_m=0.03, freqs_hz=(1.0,), mid_m=0.031)  # dips to 1 mm < 2.5 mm
    res = simulate(ref, PlantParams(), preset("pid"))
    assert res.status == "tripped"
    assert res.trips[0]["name"] == "position_limit"
    k = res.ticks_done - 1
    assert res.ticks_done < res.ticks_planned
    np.testing.assert_array_equal(res.recording.u_v[k], 0.0)  # the command sent on the trip tick is null
    assert res.recording.x_m[k].min() < 2.5e-3


def test_operator_abort_between_chunks_fades_out_and_ends() -> None:
    ref = multisine(duration_s=3.0)
    s = SimulatedRigSession(ref, PlantParams(), preset("pid"))
    s.advance(1000)
    s.request(rt.TRIP_OPERATOR_ABORT)
    while not s.finished:
        s.advance(100)
    res = s.result()
    assert res.status == "tripped" and res.trips[0]["name"] == "operator_abort"
    # the fade brings the reference to the hold position (the start) in limits[L_FADE_S] = 0.5 s
    assert res.ticks_done == pytest.approx(1000 + 500, abs=3)
    np.testing.assert_allclose(res.recording.ref_x_m[-1], s.hold_m, atol=1e-9)
    with pytest.raises(ValueError):
        s.request(rt.TRIP_POSITION_LIMIT)


def test_paper_gains_are_reported_as_failed_never_as_nan() -> None:
    ref = multisine(duration_s=1.0)
    res = simulate(ref, PlantParams(), PAPER_GAINS)
    assert res.status in ("tripped", "unstable")
    assert res.reason
    text = json.dumps(result_report(res), allow_nan=False)  # raises on NaN / inf
    assert "NaN" not in text


def test_recording_carries_normalised_estimates_and_truth() -> None:
    ref = multisine(duration_s=0.5)
    plant = PlantParams().with_factors(0.7, 1.2)
    res = simulate(ref, plant, preset("adaptive"))
    rec = res.recording
    assert rec.theta_names == ("f1", "f2", "f3")
    assert rec.theta.shape == (rec.n, 2, 3)
    np.testing.assert_allclose(rec.theta_true[:, 0], 0.7)
    np.testing.assert_allclose(rec.theta_true[:, 2], 0.84)
    assert rec.n == ref.t_s.size
    pid = simulate(ref, plant, preset("pid")).recording
    assert pid.theta.shape == (pid.n, 2, 0)


def test_bad_references_are_refused() -> None:
    ref = multisine(duration_s=0.5)
    with pytest.raises(ValueError, match="stroke"):
        SimulatedRigSession(
            SimpleNamespace(**{**vars(ref), "x_m": ref.x_m + 0.1}), PlantParams(), preset("pid")
        )
    bad_t = vars(ref).copy()
    bad_t["t_s"] = ref.t_s**1.01
    with pytest.raises(ValueError, match="uniformly"):
        SimulatedRigSession(SimpleNamespace(**bad_t), PlantParams(), preset("pid"))


def test_non_finite_command_is_reported_unstable_not_nan() -> None:
    ref = multisine(duration_s=0.5)
    s = SimulatedRigSession(ref, PlantParams(), preset("pid"))
    s._kind = 99  # an unknown kind makes controller_step return NaN: the loop must stop cleanly
    while not s.finished:
        s.advance(100)
    res = s.result()
    assert res.status == "unstable" and "unstable" in (res.reason or "")
    assert res.ticks_done == 1
    assert res.trips[0]["name"] == "command_invalid"
    np.testing.assert_array_equal(res.recording.u_v[-1], 0.0)
    json.dumps(result_report(res), allow_nan=False)


@pytest.mark.parametrize("freq_end", ["low", "high"])
@pytest.mark.parametrize("zeta_end", ["low", "high"])
def test_every_corner_of_the_allowed_valve_range_integrates(freq_end: str, zeta_end: str) -> None:
    """The server's plant ranges (roadlab_core/rig_description.py) stay inside what 4 RK4 sub-steps resolve:
    at 500 Hz and zeta 5 (allowed before) the spool mode blew the pressures up to 2900 bar in 0.2 s."""
    from roadlab_core.rig_description import PLANT_PARAMETERS

    rig = dataclasses.replace(
        PlantParams(),
        valve_freq_hz=getattr(PLANT_PARAMETERS["valve_freq_hz"], freq_end),
        valve_zeta=getattr(PLANT_PARAMETERS["valve_zeta"], zeta_end),
        valve_rate_limit_per_s=PLANT_PARAMETERS["valve_rate_limit_per_s"].high,
    )
    res = simulate(multisine(duration_s=1.0, amplitude_m=0.0), rig, preset("pid"), seed=1)
    # a loop tuned for 80 Hz may go physically unstable on a 10 Hz valve (the supervisor trips it);
    # what must not happen is a numerical blow-up: non-finite state or pressures beyond the supply
    # (an oscillation trip also ends a run "unstable": that is the physical case, allowed here)
    assert "numerically unstable" not in (res.reason or ""), res.reason
    assert "feedback" not in (res.reason or ""), res.reason
    for p in (res.recording.p_a_pa, res.recording.p_b_pa):
        assert np.all((p > -1e5) & (p < rig.supply_pressure_pa + 5e5))
