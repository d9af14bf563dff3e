"""The worker loop in-process against the real app (TestClient, SQLite and PostgreSQL), the REST
client's retry rules, the live view and the CLI's refusals."""

from __future__ import annotations

import socket
import threading
import time

import httpx
import numpy as np
import pytest
import sqlalchemy as sa

from rig_worker.backends.sim import SimRigBackend
from rig_worker.client import ApiError, Backoff, GaveUp, LeaseLostError, WorkerClient
from rig_worker.worker import Worker, WorkerConfig
from tests.auth_support import mint_token
from tests.e2e.harness import reference_csv
from tests.rig_worker.rigs import OLD_DEFAULT

# the worker heartbeats, fades out and retries on the wall clock (leases, grace periods, a live view
# thread): alone, not beside a second busy test process (tests/conftest.py, `--part`)
pytestmark = pytest.mark.serial


def _setup(client, rig_name: str, duration_s: float = 2.0, **rig_fields):
    # the double-rod rig the default (adaptive) preset was tuned for; on the differential default it
    # limit-cycles until the controllers are re-derived (issue 10) and the oscillation trip ends the run
    rig_fields.setdefault("plant", dict(OLD_DEFAULT))
    rig = client.post("/api/rigs", json={"name": rig_name, "kind": "sim", **rig_fields}).json()
    resp = client.post(
        "/api/references/upload",
        files={"file": ("r.csv", reference_csv(duration_s), "text/csv")},
        data={"rig_id": str(rig["id"]), "fade_s": "0.3"},
    )
    assert resp.status_code == 201, resp.text
    return rig, resp.json()


def _worker(client, rig_name: str, **cfg) -> Worker:
    wc = WorkerClient(
        "http://testserver",
        http=client,
        backoff=Backoff(0.01, 2.0, 0.05),
        token=mint_token("worker", rig=rig_name),
    )
    return Worker(WorkerConfig(rig_name=rig_name, rig_kind="sim", **cfg), SimRigBackend(), wc)


def test_worker_executes_runs_and_its_live_metrics_match_the_servers_report(client) -> None:
    rig, ref = _setup(client, "loop-1")
    ids = [
        client.post("/api/runs", json={"reference_id": ref["id"], "rig_id": rig["id"]}).json()["id"]
        for _ in range(3)
    ]
    worker = _worker(client, "loop-1", max_runs=3)
    assert worker.run() == 0
    assert [o.run_id for o in worker.outcomes] == ids  # claimed in creation order
    assert all(o.status == "completed" and o.uploaded for o in worker.outcomes)
    for run_id in ids:
        run = client.get(f"/api/runs/{run_id}").json()
        assert run["state"] == "completed"
        report = client.get(f"/api/runs/{run_id}/report").json()
        live = report["live_metrics"]
        for act in ("front", "rear"):
            # the worker's running sums over chunks vs the server's metrics from the uploaded recording
            assert live[act]["rmse_m"] == pytest.approx(report["actuators"][act]["rmse_m"], rel=1e-9)
            assert live[act]["max_error_m"] == pytest.approx(
                report["actuators"][act]["max_error_m"], rel=1e-12
            )
            assert live[act]["u_rms_v"] == pytest.approx(report["actuators"][act]["u_rms_v"], rel=1e-9)
        assert report["duration_s"] == pytest.approx(2.0, abs=1e-9)
        # the simulated bike's accelerometers reach the server with the recording (drive iteration's responses)
        response = report["response"]
        assert set(response) == {"axle_front_acc", "axle_rear_acc", "body_acc", "body_pitch_acc"}
        assert response["axle_front_acc"]["unit"] == "m/s^2" and response["axle_front_acc"]["rms"] > 0


def test_operator_abort_is_seen_by_the_heartbeat_and_fades_out(client) -> None:
    rig, ref = _setup(client, "loop-abort", duration_s=4.0)
    run = client.post("/api/runs", json={"reference_id": ref["id"], "rig_id": rig["id"]}).json()
    worker = _worker(client, "loop-abort", max_runs=1, real_time=True)
    t = threading.Thread(target=worker.run)
    t.start()
    deadline = time.monotonic() + 30
    while client.get(f"/api/runs/{run['id']}").json()["state"] != "running" and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.8)
    client.post(f"/api/runs/{run['id']}/abort")
    t.join(30)
    assert not t.is_alive()
    (outcome,) = worker.outcomes
    assert outcome.status == "aborted" and outcome.uploaded
    report = client.get(f"/api/runs/{run['id']}/report").json()
    (event,) = report["safety_events"]
    assert event["name"] == "operator_abort"
    # abort seen within about one heartbeat interval (+ a chunk); the fade then takes 0.5 s
    assert report["duration_s"] == pytest.approx(event["t_s"] + 0.5, abs=0.005)
    assert report["duration_s"] < 4.0


# ---- REST client ------------------------------------------------------------------------------
def _transport(responses: list) -> tuple[httpx.MockTransport, list[str]]:
    seen: list[str] = []

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(request.url.path)
        item = responses.pop(0) if len(responses) > 1 else responses[0]
        if isinstance(item, Exception):
            raise item
        return item

    return httpx.MockTransport(handler), seen


def test_client_retries_transport_errors_and_5xx_until_an_answer() -> None:
    transport, seen = _transport(
        [
            httpx.ConnectError("refused"),
            httpx.Response(503, json={"detail": "busy"}),
            httpx.Response(200, json={"ok": 1}),
        ]
    )
    c = WorkerClient(
        "http://x",
        http=httpx.Client(base_url="http://x", transport=transport),
        backoff=Backoff(0.001, 2, 0.01),
    )
    assert c.heartbeat(1, "tok", None, deadline=lambda: time.monotonic() + 5) == {"ok": 1}
    assert len(seen) == 3


def test_client_gives_up_at_the_deadline_and_never_retries_4xx() -> None:
    transport, seen = _transport([httpx.Response(502, text="bad gateway")])
    c = WorkerClient(
        "http://x",
        http=httpx.Client(base_url="http://x", transport=transport),
        backoff=Backoff(0.01, 2, 0.05),
    )
    end = time.monotonic() + 0.3
    with pytest.raises(GaveUp, match="no answer before the deadline"):
        c.heartbeat(1, "tok", None, deadline=lambda: end)
    assert time.monotonic() >= end - 0.01 and len(seen) >= 3
    transport, seen = _transport([httpx.Response(409, json={"detail": "lease expired"})])
    c = WorkerClient("http://x", http=httpx.Client(base_url="http://x", transport=transport))
    with pytest.raises(LeaseLostError, match="lease expired"):
        c.upload_result(1, {"lease_token": "t"}, b"", deadline=lambda: time.monotonic() + 5)
    assert len(seen) == 1
    transport, seen = _transport([httpx.Response(404, json={"detail": "no such rig"})])
    c = WorkerClient("http://x", http=httpx.Client(base_url="http://x", transport=transport))
    with pytest.raises(ApiError, match="no such rig") as err:
        c.register("r", "udp", "h", 1, "v")
    assert not isinstance(err.value, LeaseLostError) and len(seen) == 1


def test_result_upload_is_retried_past_the_lease_deadline_until_the_server_answers() -> None:
    """Issue 15: an upload that timed out may have been stored; the worker keeps asking (the server
    answers a repeat of the same lease and content as `duplicate`) instead of giving up at the lease."""
    transport, seen = _transport(
        [
            httpx.ReadTimeout("server busy"),
            httpx.ReadTimeout("server busy"),
            httpx.Response(503, json={"detail": "busy"}),
            httpx.Response(200, json={"run_id": 1, "state": "completed", "duplicate": True}),
        ]
    )
    c = WorkerClient(
        "http://x",
        http=httpx.Client(base_url="http://x", transport=transport),
        backoff=Backoff(0.05, 1, 0.05),
    )
    lease_end = time.monotonic()  # the lease deadline has already passed
    answer = c.upload_result(1, {"lease_token": "t"}, b"npz", deadline=lambda: lease_end)
    assert answer["duplicate"] is True and seen == ["/api/runs/1/result"] * 4


def test_client_stops_retrying_when_the_worker_stops() -> None:
    transport, _ = _transport([httpx.ConnectError("refused")])
    stop = threading.Event()
    c = WorkerClient(
        "http://x",
        http=httpx.Client(base_url="http://x", transport=transport),
        stop=stop,
        backoff=Backoff(0.01, 1, 0.01),
    )
    threading.Timer(0.1, stop.set).start()
    with pytest.raises(GaveUp, match="worker stopping"):
        c.claim(1)


# ---- live view --------------------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_live_view_binds_localhost_renders_snapshots_and_never_blocks() -> None:
    from rig_worker.live_view import LiveView, decimate

    port = _free_port()
    view = LiveView.start(host="127.0.0.1", port=port)
    try:
        n = 2000
        t = np.arange(n) / 1000.0
        x = 0.0625 + 0.01 * np.sin(2 * np.pi * t)[:, None] * np.ones((1, 2))
        window = {
            "t_s": t,
            "ref_x_m": x,
            "x_m": x + 1e-4,
            "u_v": np.zeros((n, 2)),
            "p_a_pa": np.zeros((n, 2)),
            "p_b_pa": np.zeros((n, 2)),
        }
        snap = {
            "run_id": 1, "rig_name": "sim-1", "mid_stroke_m": 0.0625, "stroke_m": 0.125, "wheelbase_m": 1.145,
            "fraction": 0.5, "elapsed_s": 1.0, "eta_s": 1.0,
            "metrics": {"front": {"rmse_m": 1e-4}, "rear": {"rmse_m": 1e-4}, "trip": None, "simulated_s": 2.0},
            "window": window,
        }  # fmt: skip
        for _ in range(500):
            view.publish(snap)  # a one-slot mailbox: returns at once whatever viser is doing
        deadline = time.monotonic() + 10
        while view.frames_rendered == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert 1 <= view.frames_rendered < 500  # renders the newest, drops the rest
        assert view.failure() is None
        with socket.create_connection(("127.0.0.1", port), timeout=2):
            pass  # listening on localhost
        clicked = threading.Event()
        view.on_abort = clicked.set
        assert view.handles.abort is not None
    finally:
        view.stop()
    # decimation keeps the peaks of what it drops
    td, yd = decimate(t, x[:, :1] * 1.0, 100)
    assert len(td) <= 100 and yd.max() == x.max() and yd.min() == x.min()


# ---- CLI ----------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            [
                "--server",
                "http://127.0.0.1:9",
                "--rig",
                "udp://10.0.0.5:5005",
                "--rig-name",
                "b",
                "--rt-priority",
                "0",
            ],
            "--rt-priority must be in 1..99",
        ),
        (["--server", "http://127.0.0.1:9", "--rig", "serial"], "--rig must be 'sim' or 'udp://HOST:PORT'"),
        (["--server", "http://127.0.0.1:9", "--rig", "udp://host"], "needs a host and a port"),
        (["--server", "http://127.0.0.1:9", "--rig", "udp://h:7"], "--rig-name is required for a udp rig"),
        (["--server", "127.0.0.1:8000", "--rig", "sim"], "--server must be an http(s) URL"),
        (["--server", "http://127.0.0.1:9", "--rig", "sim", "--viser-port", "0"], "--viser-port"),
    ],
)
def test_worker_cli_refuses_bad_arguments_in_one_line(argv: list[str], message: str, capsys) -> None:
    from roadlab_core.cli import main

    assert main(["worker", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


# ---- trips through the worker into the run report ------------------------------------------------


@pytest.mark.parametrize(
    ("fault", "name"),
    [
        ("position_nan", "feedback_nan"),
        ("pressure_nan", "feedback_nan"),
        ("position_out_of_range", "feedback_out_of_range"),
        ("pressure_out_of_range", "feedback_out_of_range"),
        ("position_stuck", "feedback_stuck"),
    ],
)
def test_sensor_fault_trips_are_in_the_run_report_for_both_actuators(
    sqlite_client, fault: str, name: str
) -> None:
    client = sqlite_client
    for actuator, act_name in enumerate(("front", "rear")):
        rig_name = f"fault-{fault}-{act_name}"
        rig, ref = _setup(
            client, rig_name, imperfections={"fault": fault, "fault_actuator": act_name, "fault_t_s": 0.7}
        )
        run = client.post("/api/runs", json={"reference_id": ref["id"], "rig_id": rig["id"]}).json()
        worker = _worker(client, rig_name, max_runs=1)
        assert worker.run() == 0
        done = client.get(f"/api/runs/{run['id']}").json()
        assert done["state"] == "failed" and done["terminal_reason"].startswith(
            f"safety trip: {act_name} actuator"
        )
        report = client.get(f"/api/runs/{run['id']}/report").json()
        (event,) = report["safety_events"]
        assert event["name"] == name and event["actuator"] == actuator and event["reaction"] == "null"
        assert event["t_s"] >= 0.7 and event["message"].endswith("valves nulled")


def test_tightened_run_limits_trip_and_are_reported(sqlite_client) -> None:
    client = sqlite_client
    rig, ref = _setup(client, "tight")
    resp = client.post(
        "/api/runs",
        json={"reference_id": ref["id"], "rig_id": rig["id"], "limits": {"following_error_m": 2e-5}},
    )
    assert resp.status_code == 201, resp.text
    run = resp.json()
    assert _worker(client, "tight", max_runs=1).run() == 0
    done = client.get(f"/api/runs/{run['id']}").json()
    assert done["state"] == "failed" and "following error" in done["terminal_reason"]
    report = client.get(f"/api/runs/{run['id']}/report").json()
    (event,) = report["safety_events"]
    assert event["name"] == "following_error" and event["reaction"] == "fade" and abs(event["value"]) > 2e-5
    assert report["duration_s"] == pytest.approx(event["t_s"] + 0.5, abs=0.002)  # faded out over fade_s


def test_worker_publishes_to_the_live_view_while_a_run_executes(sqlite_client) -> None:
    from rig_worker.live_view import LiveView

    client = sqlite_client
    rig, ref = _setup(client, "viewed", duration_s=1.5)
    client.post("/api/runs", json={"reference_id": ref["id"], "rig_id": rig["id"]})
    view = LiveView.start(host="127.0.0.1", port=_free_port())
    try:
        wc = WorkerClient(
            "http://testserver",
            http=client,
            backoff=Backoff(0.01, 2.0, 0.05),
            token=mint_token("worker", rig="viewed"),
        )
        worker = Worker(
            WorkerConfig(rig_name="viewed", rig_kind="sim", max_runs=1, real_time=True),
            SimRigBackend(),
            wc,
            view,
        )
        assert worker.run() == 0
        assert worker.outcomes[0].status == "completed"
        assert view.frames_rendered >= 3  # 1.5 s at <= 10 Hz, newest snapshot only
        assert view.failure() is None
        deadline = time.monotonic() + 5  # the newest snapshot (the end of the run) is rendered soon after
        while "100.0 %" not in view.handles.status.content and time.monotonic() < deadline:
            time.sleep(0.05)
        assert "**run " in view.handles.status.content and "100.0 %" in view.handles.status.content
    finally:
        view.stop()


def test_a_latched_trip_blocks_the_next_run_until_its_cause_is_gone(sqlite_client) -> None:
    client = sqlite_client
    fault = {"fault": "position_nan", "fault_actuator": "rear", "fault_t_s": 0.7}
    rig, ref = _setup(client, "latch", imperfections=fault)

    def one_run() -> dict:
        run = client.post("/api/runs", json={"reference_id": ref["id"], "rig_id": rig["id"]}).json()
        assert worker.execute(worker.client.claim(worker._worker_id())).run_id == run["id"]
        return client.get(f"/api/runs/{run['id']}").json()

    worker = _worker(client, "latch")
    worker._register()
    first = one_run()
    assert first["state"] == "failed" and "feedback x is not a number" in first["terminal_reason"]
    # the sensor now reads NaN at rest too: the latch may not be reset, the rig does not start
    client.patch(f"/api/rigs/{rig['id']}", json={"imperfections": {**fault, "fault_t_s": 0.0}})
    second = one_run()
    assert second["state"] == "failed" and second["timestamps"]["started_at"] is None
    assert f"latched trip of run {first['id']} (feedback_nan)" in second["terminal_reason"]
    assert "rear feedback is not finite" in second["terminal_reason"]
    # sensor repaired: the latch resets and the run completes
    client.patch(f"/api/rigs/{rig['id']}", json={"imperfections": {}})
    third = one_run()
    assert third["state"] == "completed"


def test_a_failed_side_task_stops_the_worker_after_fading_out(sqlite_client) -> None:
    from rig_worker.live_view import LiveView

    client = sqlite_client
    rig, ref = _setup(client, "side", duration_s=3.0)
    runs = [
        client.post("/api/runs", json={"reference_id": ref["id"], "rig_id": rig["id"]}).json()
        for _ in range(2)
    ]
    view = LiveView.start(host="127.0.0.1", port=_free_port())

    def broken_render(_snapshot) -> None:
        raise RuntimeError("renderer crashed")

    view._render = broken_render  # the live view's own thread fails on the first snapshot
    try:
        wc = WorkerClient(
            "http://testserver",
            http=client,
            backoff=Backoff(0.01, 2.0, 0.05),
            token=mint_token("worker", rig="side"),
        )
        worker = Worker(
            WorkerConfig(rig_name="side", rig_kind="sim", real_time=True), SimRigBackend(), wc, view
        )
        assert worker.run() == 1  # stopped, not serving on with a dead side task
    finally:
        view.stop()
    first = client.get(f"/api/runs/{runs[0]['id']}").json()
    assert first["state"] == "aborted"
    assert "live view failed: RuntimeError: renderer crashed" in first["terminal_reason"]
    assert "faded out" in first["terminal_reason"]
    assert client.get(f"/api/runs/{runs[1]['id']}").json()["state"] == "queued"  # never claimed


def test_a_worker_the_server_forgot_registers_again_and_serves_on(client, migrated_database_url) -> None:
    """A server restarted on a fresh or restored database answers the old worker id's claims with 404."""
    rig, ref = _setup(client, "forgotten")
    worker = _worker(client, "forgotten", max_runs=1, idle_poll_min_s=0.02, idle_poll_max_s=0.05)
    events: list[str] = []
    worker.on_event = lambda kind, _data: events.append(kind)
    failures: list[BaseException] = []
    # its first claim waits until the row is gone: a claim in flight while the row is deleted would see
    # the row vanish mid-transaction (a 500, which TestClient raises in the worker's thread)
    gate, claim = threading.Event(), worker.client.claim
    worker.client.claim = lambda worker_id: gate.wait(30) and claim(worker_id)  # type: ignore[method-assign]

    def serve() -> None:
        try:
            worker.run()
        except BaseException as exc:  # noqa: BLE001 - the assertion below shows it
            failures.append(exc)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while worker.worker_id is None and time.monotonic() < deadline:
        time.sleep(0.01)
    first = worker.worker_id
    engine = sa.create_engine(migrated_database_url)
    with engine.begin() as conn:
        conn.execute(sa.text("DELETE FROM workers WHERE id = :id"), {"id": first})
    engine.dispose()
    run_id = client.post("/api/runs", json={"reference_id": ref["id"], "rig_id": rig["id"]}).json()["id"]
    gate.set()
    thread.join(timeout=60)
    assert not thread.is_alive() and not failures, failures
    assert events[:2] == ["registered", "registered"]  # registered again (SQLite may hand out the same id)
    assert [(o.run_id, o.status) for o in worker.outcomes] == [(run_id, "completed")]
    assert client.get(f"/api/runs/{run_id}").json()["state"] == "completed"


def test_a_stopping_workers_upload_gives_up_after_its_grace_instead_of_lingering(monkeypatch) -> None:
    """A worker told to stop (SIGTERM, or its parent died) whose server never answers again exits after
    STOPPING_UPLOAD_CONFIRM_S, not after the ten minutes a running worker keeps asking."""
    import rig_worker.client as wc  # the module's tunable, shortened for the test

    monkeypatch.setattr(wc, "STOPPING_UPLOAD_CONFIRM_S", 0.3)
    transport, seen = _transport([httpx.ConnectError("refused")])
    stop = threading.Event()
    c = WorkerClient(
        "http://x", http=httpx.Client(base_url="http://x", transport=transport), stop=stop,
        backoff=Backoff(0.02, 1, 0.02),
    )  # fmt: skip
    lease_end = time.monotonic()
    threading.Timer(0.2, stop.set).start()
    t0 = time.monotonic()
    with pytest.raises(GaveUp, match="no answer before the deadline"):
        c.upload_result(1, {"lease_token": "t"}, b"npz", deadline=lambda: lease_end)
    assert 0.45 < time.monotonic() - t0 < 5.0 and len(seen) > 5  # kept asking until 0.3 s after the stop
