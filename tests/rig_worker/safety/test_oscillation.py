"""The supervisor's oscillation (limit-cycle) detector: synthetic signals with a known answer, a
deliberately unstable gain on each actuator in the compiled loop, the worker's report, and no
false trip on ordinary runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rig_worker.controllers import layout as L
from rig_worker.controllers.presets import PRESETS
from rig_worker.plant.params import PlantParams
from rig_worker.safety import runtime as rt
from rig_worker.safety.trips import trip_record
from rig_worker.sim.road_reference import road_reference
from rig_worker.sim.session import SimulatedRigSession, simulate
from tests.rig_worker.rigs import old_rig

DT = 1e-3


def _limits(**kw: float) -> np.ndarray:
    return rt.make_limits(
        stroke_m=0.125, margin_m=0.0025, following_error_m=0.02, pressure_max_pa=240e5, **kw
    )


def _drive(
    u_of_t, v_of_t, seconds: float, limits: np.ndarray | None = None
) -> tuple[np.ndarray, float | None]:
    """Feed check_and_limit with reference velocity v_of_t(t) (2,) and command u_of_t(t) (2,); the
    position is held exactly on the reference so no other detector can fire. Returns (state, trip time)."""
    lim = _limits() if limits is None else limits
    state = rt.new_state()
    n = int(round(seconds / DT))
    for k in range(n):
        t = k * DT
        v = np.asarray(v_of_t(t), dtype=float)
        ref = np.zeros((2, 4))
        ref[:, 0] = 0.0625 + 0.001 * np.sin(2 * np.pi * 0.37 * t)  # the position varies: not "stuck"
        ref[:, 1] = v
        meas = np.zeros((2, 3))
        meas[:, 0] = ref[:, 0]
        meas[:, 1] = 100e5
        meas[:, 2] = 60e5
        u = np.asarray(u_of_t(t), dtype=float).copy()
        rt.check_and_limit(state, lim, t, ref, meas, u)
        if state[rt.S_TRIP_CODE] != rt.TRIP_NONE:
            return state, t
    return state, None


@pytest.mark.parametrize("actuator", [0, 1])
@pytest.mark.parametrize("freq_hz", [25.0, 59.0, 110.0])
def test_an_unexplained_oscillation_trips_within_the_latency_bound_and_names_itself(
    actuator: int, freq_hz: float
) -> None:
    onset = 1.0
    amp = 2.0 * 2.0 * 0.5 * math.sqrt(2.0)  # band rms = 2 x the 0.5 V floor

    def u(t: float) -> np.ndarray:
        out = 30.0 * 0.05 * np.sin(2 * np.pi * 2.0 * t) * np.ones(2)  # explained: the reference's 2 Hz motion
        if t >= onset:
            out[actuator] += amp * math.sin(2 * np.pi * freq_hz * (t - onset))
        return out

    state, t_trip = _drive(u, lambda t: 0.05 * np.sin(2 * np.pi * 2.0 * t) * np.ones(2), 2.5)
    assert t_trip is not None
    latency = t_trip - onset
    assert 0.25 <= latency <= 0.25 + rt.OSC_LATENCY_SLACK_S
    rec = trip_record(state, _limits())
    assert rec is not None
    assert rec["name"] == "oscillation" and rec["actuator"] == actuator and rec["reaction"] == "fade"
    assert freq_hz / 1.5 < rec["frequency_hz"] < freq_hz * 1.5
    assert rec["value"] == pytest.approx(amp / math.sqrt(2), rel=0.35)
    assert "oscillates" in rec["message"] and state[rt.S_MODE] == rt.MODE_FADING


def test_command_at_frequencies_the_reference_contains_does_not_trip() -> None:
    # a sweep 5 -> 80 Hz in the reference and a command that follows it with 3x its feed-forward:
    # large band power everywhere, but the reference explains it
    def sweep_v(t: float) -> np.ndarray:
        f = 5.0 + 75.0 * t / 4.0
        phase = 2 * np.pi * (5.0 * t + 75.0 * t * t / 8.0)
        return 0.1 * np.sin(phase) * np.ones(2) * min(1.0, 20.0 / f)

    _, t_trip = _drive(lambda t: 3.0 * 30.0 * sweep_v(t), sweep_v, 4.0)
    assert t_trip is None


def test_small_oscillations_below_the_floor_and_short_bursts_do_not_trip() -> None:
    small = 0.8 * 0.5 * math.sqrt(2.0)  # band rms 0.4 V < 0.5 V floor
    _, t_trip = _drive(
        lambda t: small * math.sin(2 * np.pi * 60 * t) * np.ones(2), lambda t: np.zeros(2), 2.0
    )
    assert t_trip is None

    def burst(t: float) -> np.ndarray:  # 2 V at 60 Hz for 50 ms (3 cycles) every second: a transient
        return (2.0 * math.sin(2 * np.pi * 60 * t) if (t % 1.0) < 0.05 else 0.0) * np.ones(2)

    _, t_trip = _drive(burst, lambda t: np.zeros(2), 3.0)
    assert t_trip is None


def test_the_detector_can_be_disabled() -> None:
    lim = _limits(oscillation_floor_v=0.0)
    _, t_trip = _drive(
        lambda t: 5.0 * math.sin(2 * np.pi * 60 * t) * np.ones(2), lambda t: np.zeros(2), 2.0, lim
    )
    assert t_trip is None


def test_band_filters_peak_at_their_centre_with_unit_gain() -> None:
    from scipy.signal import freqz

    coef = rt.oscillation_coefficients(DT)
    for (b0, b1, b2, a1, a2), fc in zip(coef, rt.OSC_BANDS_HZ, strict=True):
        w, h = freqz([b0, b1, b2], [1.0, a1, a2], worN=[fc, fc * 3, fc / 3], fs=1 / DT)
        assert abs(h[0]) == pytest.approx(1.0, abs=1e-6)
        assert abs(h[1]) < 0.25 and abs(h[2]) < 0.25


@pytest.fixture(scope="module")
def road() -> object:
    return road_reference("C", 30 / 3.6, 6.0, seed=1)[0]


@pytest.mark.parametrize("actuator", [0, 1])
def test_deliberately_unstable_gain_in_the_compiled_loop_ends_unstable_and_fades_out(
    road, actuator: int
) -> None:
    session = SimulatedRigSession(road, PlantParams(double_rod=False), PRESETS["pid"], seed=3)
    # this actuator's feedback gains (Kp, Ki, Kd) x3, far beyond the preset's loop-gain margin (x2.38 in
    # valve gain, docs/simulation.md); Kp alone x5 stays stable: the derivative term dominates at the crossover
    for gain in (L.PID_KP, L.PID_KI, L.PID_KD):
        session._cparams[actuator, gain] *= 3.0
    while not session.finished:
        session.advance(500)
    res = session.result()
    assert res.status == "unstable"
    (trip,) = res.trips
    assert trip["name"] == "oscillation" and trip["actuator"] == actuator
    # the other actuator stayed healthy until the end; the run faded out over fade_s after the trip
    # (within 2 ticks plus rounding: the fade starts on the tick after the trip latches)
    assert res.ticks_done * DT == pytest.approx(trip["t_s"] + 0.5, abs=2.5e-3)
    assert trip["t_s"] < 5.5  # the loop diverges into a limit cycle well before the 6 s run ends


@pytest.mark.parametrize(
    "name", ["pid", "pid-dp", "backstepping", "adaptive", "adaptive-identified", "adaptive-extended"]
)
@pytest.mark.parametrize("factors", [(1.0, 1.0), (0.7, 1.2)])
def test_no_ordinary_run_trips_the_detector(road, name: str, factors: tuple[float, float]) -> None:
    # the re-tuned presets on the default (differential) rig; the two presets not re-tuned for it
    # on the double-rod rig they were tuned for
    rig = (
        PlantParams(double_rod=False) if name in ("pid", "pid-dp", "backstepping", "adaptive") else old_rig()
    )
    res = simulate(road, rig.with_factors(*factors), PRESETS[name], seed=3)
    assert res.status == "completed", res.reason
    assert res.trips == []


def test_a_valve_three_times_too_strong_makes_roadlab_simulate_report_an_oscillation(
    tmp_path, capsys
) -> None:
    import json

    from roadlab_core.cli import main

    t = np.arange(0, 3.0, 0.002)
    x = 0.004 * np.sin(2 * np.pi * 1.3 * t)
    path = tmp_path / "r.csv"
    np.savetxt(path, np.c_[t, x, x], delimiter=",", header="t,x_front,x_rear", comments="")
    assert (
        main(
            [
                "simulate",
                "--reference",
                str(path),
                "--controller",
                "pid",
                "--valve-gain-factor",
                "3",
                "--json",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "unstable"
    assert [tr["name"] for tr in out["trips"]] == ["oscillation"]


def test_the_worker_reports_an_oscillating_sim_rig_as_a_failed_run_with_the_named_trip(sqlite_url) -> None:
    from rig_worker.backends.sim import SimRigBackend
    from rig_worker.client import Backoff, WorkerClient
    from rig_worker.worker import Worker, WorkerConfig
    from server.main import create_app
    from server.migrate import upgrade
    from tests.auth_support import mint_token, signed_in_client
    from tests.e2e.harness import reference_csv

    upgrade(sqlite_url)
    with signed_in_client(create_app()) as client:
        rig = client.post(
            "/api/rigs", json={"name": "osc", "kind": "sim", "imperfections": {"valve_gain_factor": 3.0}}
        ).json()
        ref = client.post(
            "/api/references/upload",
            files={"file": ("r.csv", reference_csv(2.0), "text/csv")},
            data={"rig_id": str(rig["id"]), "fade_s": "0.3"},
        ).json()
        run = client.post(
            "/api/runs", json={"reference_id": ref["id"], "rig_id": rig["id"], "controller": {"kind": "pid"}}
        ).json()
        wc = WorkerClient(
            "http://testserver",
            http=client,
            backoff=Backoff(0.01, 2.0, 0.05),
            token=mint_token("worker", rig="osc"),
        )
        worker = Worker(WorkerConfig(rig_name="osc", rig_kind="sim", max_runs=1), SimRigBackend(), wc)
        assert worker.run() == 0
        done = client.get(f"/api/runs/{run['id']}").json()
        assert done["state"] == "failed" and "oscillates" in done["terminal_reason"]
        (event,) = client.get(f"/api/runs/{run['id']}/report").json()["safety_events"]
        assert event["name"] == "oscillation" and event["reaction"] == "fade"
