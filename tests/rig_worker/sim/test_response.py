"""Response channels of the simulated rig: the bike's axle and body accelerations in the run recording."""

from __future__ import annotations

import numpy as np
from scipy import signal

from rig_worker.controllers.presets import preset
from rig_worker.plant.params import PlantParams
from rig_worker.sim import SimulatedRigSession, simulate
from rig_worker.sim.session import RESPONSE_NAMES, RESPONSE_UNITS
from roadlab_core.wire.run_recording import RunRecording
from tests.rig_worker.sim.refs import multisine


def test_axle_accelerations_follow_the_pistons_below_wheel_hop():
    """At 0.6 and 1.1 Hz (wheel hop ~18 Hz, body heave ~1.5 Hz) the tyre barely deflects: axle = piston acceleration.

    Both low-passed at 4 Hz (zero phase): the piston's own jitter (valve, sensor noise through the
    loop) is far above the wheel hop and the tyre filters it out of the axle."""
    ref = multisine(duration_s=8.0, amplitude_m=0.02, freqs_hz=(0.6, 1.1))
    result = simulate(ref, PlantParams(double_rod=False), preset("pid"))
    rec = result.recording
    assert result.status == "completed"
    assert rec.response_names == RESPONSE_NAMES and rec.response_units == RESPONSE_UNITS
    assert rec.response.shape == (rec.n, 4)
    dt = result.dt_s
    # the piston's acceleration from its true positions (2nd difference, centred on the tick)
    sos = signal.butter(4, 4.0, fs=1 / dt, output="sos")
    piston = signal.sosfiltfilt(sos, np.diff(result.x_true_m, 2, axis=0) / dt**2, axis=0)
    steady = slice(1500, rec.n - 500)
    for i, name in enumerate(("axle_front_acc", "axle_rear_acc")):
        # tick k's mean acceleration sits half a tick after tick k, the centred 2nd difference one tick
        axle = signal.sosfiltfilt(sos, rec.response_channel(name)[1:-1])
        err = axle[steady] - piston[steady, i]
        rel = np.sqrt(np.mean(err**2)) / np.sqrt(np.mean(piston[steady, i] ** 2))
        assert rel < 0.05, (name, rel)


def test_accelerations_integrate_to_the_velocity_states():
    """Each value is (v_end - v_start) / dt of its tick: the sum is the final velocity, chunked or not."""
    ref = multisine(duration_s=2.0)
    plant = PlantParams(double_rod=False)
    session = SimulatedRigSession(ref, plant, preset("pid"))
    while not session.finished:
        session.advance(333)
    rec = session.recording()
    from rig_worker.sim.kernel import RESP_STATES  # the state indices the channels differentiate

    final = session.state_vector[list(RESP_STATES)]
    np.testing.assert_allclose(rec.response.sum(axis=0) * session.dt_s, final, rtol=1e-9, atol=1e-12)
    tail = session.recording(start_tick=1000)
    np.testing.assert_array_equal(tail.response, rec.response[1000:])
    one_shot = simulate(ref, plant, preset("pid"))
    np.testing.assert_array_equal(one_shot.recording.response, rec.response)


def test_no_bike_no_response_and_the_recording_round_trip():
    ref = multisine(duration_s=1.0)
    bare = simulate(ref, PlantParams(double_rod=False, with_bike=False), preset("pid")).recording
    assert bare.response.shape == (bare.n, 0) and bare.response_names == ()
    rec = simulate(ref, PlantParams(double_rod=False), preset("pid")).recording
    back = RunRecording.from_npz_bytes(rec.to_npz_bytes())
    np.testing.assert_array_equal(back.response, rec.response)
    assert back.response_names == rec.response_names and back.response_units == rec.response_units
