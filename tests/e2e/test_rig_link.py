"""The UDP rig link with the worker's udp backend and `roadlab rig-emulator` as separate processes over loopback.

The worker side runs in this process (the same `UdpRigSession` `roadlab worker --rig udp://`
uses); the rig is a `roadlab rig-emulator` process. Timing-critical loops ask for SCHED_FIFO
(tests/e2e/rig_link.py RT_PRIORITY): the machine is 2 cores shared with other work.
"""

from __future__ import annotations

import dataclasses
import os
import random
from collections.abc import Callable, Iterator

import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt

from rig_worker.backends.base import RunSpec
from rig_worker.backends.sim import SimRigBackend
from rig_worker.backends.udp import UdpRigBackend, UdpRigSession
from rig_worker.link import protocol as lp
from rig_worker.link.timing import RealTimeOptions, apply_real_time
from rig_worker.safety.config import supervisor_limits
from rig_worker.safety.trips import trip_records
from roadlab_core.wire.reference_samples import ReferenceSamples
from tests.e2e.rig_link import Commanders, Emulator, kill_a_driving_worker, sine_reference, start_emulator

RIG = {"geometry": {"stroke_m": 0.125}, "limits": {}}
RT = RealTimeOptions(rt_priority=10)


@pytest.fixture(scope="module")
def backend_warm() -> Iterator[None]:
    """Compiled loop tick; this test process's other threads one priority below the loop thread while
    these tests run (as `roadlab worker --rt-priority` does), normal priority again afterwards."""
    UdpRigBackend("127.0.0.1:9", RT).warm_up()
    granted = apply_real_time(RealTimeOptions(rt_priority=9))
    yield
    if granted["rt_priority"] is not None:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


@pytest.fixture
def emulator(backend_warm: None) -> Iterator[Emulator]:
    emu = start_emulator()
    yield emu
    emu.kill()


def _spec(
    reference: ReferenceSamples, controller: str = "adaptive", run_id: int = 1, double_rod: bool | None = None
) -> RunSpec:
    """The run on RIG; with `double_rod`, on that cylinder (the udp rig's geometry, the sim rig's plant)."""
    if double_rod is None:
        return RunSpec(run_id, reference, RIG, controller, {}, supervisor_limits(RIG, None))
    rig = {**RIG, "geometry": {**RIG["geometry"], "double_rod": double_rod}}
    return RunSpec(
        run_id, reference, rig, controller, {}, supervisor_limits(rig, None), {"double_rod": double_rod}
    )


def _open(emu: Emulator, reference: ReferenceSamples, spec: RunSpec | None = None) -> UdpRigSession:
    session = UdpRigBackend(emu.address, RT).open(spec or _spec(reference))
    assert isinstance(session, UdpRigSession)
    ready = session.readiness()  # as the worker's pre-flight: the rig reports, hydraulics on
    assert ready.ready, ready.reason
    return session


def _drive(session: UdpRigSession, at_tick: dict[int, Callable[[], None]] | None = None) -> None:
    pending = dict(at_tick or {})
    while not session.done:
        session.advance(10)
        for k in [k for k in pending if session.tick >= k]:
            pending.pop(k)()


def _rmse(rec, from_s: float = 0.0) -> np.ndarray:
    keep = rec.t_s >= from_s
    e = rec.ref_x_m[keep] - rec.x_m[keep]
    return np.sqrt(np.mean(e**2, axis=0))


CLEAN_TIMING = 0.01  # a run that kept 1 kHz: at most 1 % of its ticks irregular (see _irregular_ticks)


def _irregular_ticks(diag: dict, emu_before: dict, emu_after: dict) -> dict[str, int]:
    """What broke the 1 kHz exchange during a run, on either side: the worker's ticks without a fresh
    measurement and its missed deadlines, the emulator's missed cycles (a whole period skipped). A tick
    that merely starts late is not counted: the loop is rig-clocked, it runs on the rig's frame."""
    return {
        "no_fresh_frame": int(diag["link"]["missing_ticks"]),
        "worker_missed": int(diag["loop_timing"]["missed"]),
        "rig_missed": int(emu_after["loop"]["missed"] - emu_before["loop"]["missed"]),
    }


@pytest.mark.parametrize("double_rod", [False, True], ids=["differential", "double-rod"])
def test_a_full_run_tracks_within_10_percent_of_the_simulated_backend(
    backend_warm: None, double_rod: bool
) -> None:
    """The udp loop tracks within 10 % of the simulated backend on the same plant, whenever it ran at 1 kHz.

    A run whose timing was not clean (more than CLEAN_TIMING of its ticks missed or without a fresh
    frame, on either side: the machine is 2 cores shared with other work) measures the machine,
    not the link: it is run again, up to 3 runs, and every run's numbers are in the failure message.
    The 10 % bound holds for every clean run; a run with a trip, or a missed-tick share of 1 % or
    more, fails whatever its timing."""
    # the rig record's cylinder is the one the emulator plays: the controllers' design model is derived
    # from it (a double-rod design model on the differential rig limit-cycles at 40-70 Hz: the trip)
    ref = sine_reference(4.0)
    spec = _spec(ref, double_rod=double_rod)
    # the oracle: the simulated backend on the same plant, its tracking averaged over 8 noise seeds
    # (one seed scatters about +/-1 %); after the fade-in
    sims = []
    for seed in range(8):
        sim = SimRigBackend().open(dataclasses.replace(spec, imperfections={"seed": seed}))
        while not sim.done:
            sim.advance(1000)
        sims.append(_rmse(sim.recording(), 0.5))
    sim_rmse = np.mean(sims, axis=0)
    runs = []
    for _attempt in range(3):
        emulator = start_emulator("--plant", f"double_rod={str(double_rod).lower()}")
        session = _open(emulator, ref, spec)
        try:
            before = emulator.stats()
            _drive(session)
            after = emulator.stats()
            assert trip_records(session.state, session.limits) == []
            assert session.tick == session.n_ticks
            udp = session.recording()
            diag = session.diagnostics()
        finally:
            session.close()
            emulator.kill()
        timing = diag["loop_timing"]
        assert timing["ticks"] == ref.t_s.size and timing["missed"] < 0.01 * ref.t_s.size, timing
        assert diag["link"]["corrupt"] == 0 and diag["link"]["applied"] >= 0.95 * ref.t_s.size
        irregular = _irregular_ticks(diag, before, after)
        udp_rmse = _rmse(udp, 0.5)
        runs.append({"ratio": (udp_rmse / sim_rmse).round(3).tolist(), **irregular})
        if sum(irregular.values()) <= CLEAN_TIMING * ref.t_s.size:
            assert np.all(udp_rmse <= 1.10 * sim_rmse), (udp_rmse, sim_rmse, runs, timing)
            break
    else:
        pytest.fail(f"no run kept 1 kHz on this machine (> {CLEAN_TIMING:.1%} irregular ticks): {runs}")
    # the rig's response channels (WELCOME codes 1-4) are recorded with their names and units; the wheel
    # pans' accelerometers read the reference's acceleration (oracle) up to the tracking error
    names = tuple(lp.RESPONSE_CHANNELS[c][0] for c in (1, 2, 3, 4))
    assert udp.response_names == names and udp.response.shape == (udp.n, 4)
    assert udp.response_units == ("m/s^2", "m/s^2", "m/s^2", "rad/s")
    # (below 10 Hz: above it the pans carry the valve's and the controller's own high-frequency motion)
    keep = udp.t_s >= 0.5
    sos = butter(4, 10.0, fs=1000.0, output="sos")
    for i in range(2):
        acc, ref_a = sosfiltfilt(sos, udp.response[:, i])[keep], udp.ref_a_m_s2[keep, i]
        corr, ratio = np.corrcoef(acc, ref_a)[0, 1], np.sqrt(np.mean(acc**2) / np.mean(ref_a**2))
        assert corr > 0.95 and 0.85 < ratio < 1.15, (i, corr, ratio)


def test_one_percent_loss_and_short_bursts_do_not_trip_a_long_burst_does(backend_warm: None) -> None:
    # 1 % random loss both ways and a 10 ms total blackout every 0.5 s: below the 20 ms watchdogs
    emu = start_emulator("--loss", "0.01", "--burst-ms", "10", "--burst-every-s", "0.5")
    try:
        ref = sine_reference(3.0)
        session = _open(emu, ref)
        try:
            _drive(session)
            assert trip_records(session.state, session.limits) == []
            link = session.diagnostics()["link"]
        finally:
            session.close()
        assert link["lost"] > 0.005 * ref.t_s.size and link["longest_gap_ticks"] >= 8, link
        assert emu.stats()["watchdog_nulls"] == 0
        # a 60 ms blackout: both watchdogs fire; the worker nulls at once (no fade: the link is gone)
        emu.control({"faults": {"loss": 0.0, "burst_every_s": 0.0}})
        session = _open(emu, ref)
        try:
            t_burst = 1.5
            _drive(session, {int(t_burst * 1000): lambda: emu.control({"faults": {"burst_now_ms": 60}})})
            (trip, *_) = trip_records(session.state, session.limits)
            rec = session.recording()
        finally:
            session.close()
        assert trip["name"] == "link_watchdog" and trip["reaction"] == "null", trip
        assert t_burst < trip["t_s"] < t_burst + 0.05 and trip["value"] > 0.02
        assert np.all(rec.u_v[rec.t_s >= trip["t_s"]] == 0.0)
        assert emu.stats()["watchdog_nulls"] >= 1
    finally:
        emu.kill()


@pytest.mark.parametrize(("fault", "bit"), [("estop", lp.ST_ESTOP), ("interlock_open", lp.ST_INTERLOCK_OPEN)])
def test_estop_and_interlock_trip_the_run_in_the_cycle_their_bit_arrives(
    emulator: Emulator, fault: str, bit: int
) -> None:
    session = _open(emulator, sine_reference(3.0))
    try:
        _drive(session, {1200: lambda: emulator.control({"faults": {fault: True}})})
        trace = session.link_trace()
        (trip, *_) = trip_records(session.state, session.limits)
        rec = session.recording()
    finally:
        session.close()
    assert trip["name"] == "rig_status" and trip["reaction"] == "null"
    assert lp.STATUS_NAMES[bit] in trip["message"]
    carried = np.nonzero(trace["status"] & bit)[0]
    assert carried.size, "the trip's own tick (the first to carry the bit) is in the trace"
    first = int(carried[0])
    assert trip["t_s"] == pytest.approx(rec.t_s[first], abs=1e-9)  # the same tick: within one cycle
    assert np.all(rec.u_v[first:] == 0.0) and session.tick == first + 1 == rec.t_s.size


def test_corrupt_duplicated_reordered_and_replayed_frames_are_never_applied(backend_warm: None) -> None:
    emu = start_emulator("--corrupt", "0.03", "--duplicate", "0.03", "--reorder", "0.03")
    try:
        ref = sine_reference(2.5)
        first = _open(emu, ref)  # an earlier session whose frames get replayed into the next one
        first.close()
        session = _open(emu, ref)
        try:
            _drive(
                session,
                {800: lambda: emu.control({"replay": 200}), 1600: lambda: emu.control({"replay": 200})},
            )
            assert trip_records(session.state, session.limits) == []
            link = session.diagnostics()["link"]
            seq = session.link_trace()["seq"]
            rec = session.recording()
        finally:
            session.close()
    finally:
        emu.kill()
    assert link["corrupt"] > 0 and link["duplicates"] > 0 and link["reordered"] > 0, link
    assert link["stale_session"] > 0, link  # the first session's frames
    assert np.all(np.diff(seq) >= 0)  # never an older frame after a newer one
    x = rec.x_m
    assert np.all(np.isfinite(x)) and np.all(np.abs(x - 0.0625) < 0.01)  # no garbage from a corrupt frame


def test_killing_the_emulator_ends_the_run_with_the_reason_and_the_valves_nulled(backend_warm: None) -> None:
    emu = start_emulator()
    session = _open(emu, sine_reference(3.0))
    try:
        _drive(session, {1000: emu.kill})
        (trip, *_) = trip_records(session.state, session.limits)
        rec = session.recording()
    finally:
        session.close()
    assert trip["name"] == "link_watchdog" and "no fresh frame" in trip["message"]
    assert 1.0 < trip["t_s"] < 1.1
    assert np.all(rec.u_v[rec.t_s >= trip["t_s"]] == 0.0) and session.tick < session.n_ticks


def test_a_worker_killed_at_random_moments_gets_its_valves_nulled_within_the_watchdog(
    emulator: Emulator,
) -> None:
    """50 kills of a commanding process (the rig cannot tell it from a worker): the rig nulls every time."""
    rng = random.Random(12)
    commanders = Commanders(emulator.address)
    try:
        events = [kill_a_driving_worker(emulator, commanders, 0.3 if i % 2 else -0.3, rng) for i in range(50)]
    finally:
        commanders.close()
    since_kill = sorted(e["since_kill_s"] for e in events)
    # the rule: the first cycle past 20 ms without a command nulls the valves (one 1 ms cycle of
    # granularity, 0.5 ms for the clock reads), counted from the cycle's deadline: the emulator is a
    # process on a shared 2-core VM, whose SCHED_FIFO cycles still start up to a few ms late at times
    assert all(e["since_last_command_s"] - e["cycle_late_s"] <= 0.020 + 0.0015 for e in events), events
    # and as the worker's killer sees it: within the watchdog plus that lateness (5 ms at worst measured
    # over 1000 kills at load 10, benchmarks/rig_link.py)
    assert since_kill[-1] <= 0.020 + 0.005, since_kill[-5:]
