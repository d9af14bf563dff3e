"""The run state machine: every legal and illegal transition, and the API enforcing it."""

from __future__ import annotations

import itertools

import pytest

from server.db import utcnow
from server.errors import Conflict
from server.runs.lifecycle import LEGAL_TRANSITIONS, transition
from server.runs.models import RUN_STATES, TERMINAL_STATES, Run
from tests.server.runs.lab import Lab, make_reference

EXPECTED_LEGAL = {
    ("queued", "claimed"),
    ("queued", "aborted"),
    ("claimed", "queued"),  # released before start
    ("claimed", "running"),
    ("claimed", "failed"),
    ("claimed", "aborted"),
    ("claimed", "interrupted"),
    ("running", "completed"),
    ("running", "failed"),
    ("running", "aborted"),
    ("running", "interrupted"),
}


@pytest.mark.parametrize(("current", "new"), list(itertools.product(RUN_STATES, RUN_STATES)))
def test_transition_table(current: str, new: str) -> None:
    run = Run(
        id=1, state=current, lease_expires_at=utcnow(), lease_token="t", claimed_at=utcnow(), worker_id=3
    )
    if (current, new) in EXPECTED_LEGAL:
        now = utcnow()
        transition(run, new, now, "why")
        assert run.state == new
        if new == "queued":  # back in the queue the claim is forgotten
            assert (run.lease_token, run.lease_expires_at, run.claimed_at, run.worker_id) == (None,) * 4
            assert run.finished_at is None and run.terminal_reason is None
            return
        stamp = {"claimed": run.claimed_at, "running": run.started_at}.get(new, run.finished_at)
        assert stamp == now
        if new in TERMINAL_STATES:
            assert run.terminal_reason == "why" and run.lease_expires_at is None
    else:
        with pytest.raises(Conflict):
            transition(run, new, utcnow())
        assert run.state == current


def test_table_covers_every_state() -> None:
    assert set(LEGAL_TRANSITIONS) == set(RUN_STATES)
    assert all(not LEGAL_TRANSITIONS[s] for s in TERMINAL_STATES)


def test_full_lifecycle_with_timestamps_and_traceability(client) -> None:
    lab = Lab(client)
    rig = lab.rig("sim-1", imperfections={"seed": 1})
    ref = make_reference(duration_s=2.0)
    run = lab.run(rig["id"], ref, controller={"kind": "pid", "gains": {"kp": 50.0}}, priority=3)
    assert run["state"] == "queued" and run["attempt"] == 1 and run["priority"] == 3
    assert run["reference_duration_s"] == 2.0
    assert run["traceability"]["gains"] == {"kp": 50.0} and run["traceability"]["server_version"]

    worker = lab.register()
    claim = lab.claim(worker)
    assert claim is not None and claim["run"]["id"] == run["id"]
    assert claim["controller"] == {"kind": "pid", "gains": {"kp": 50.0}}
    assert claim["plant"] == {} and claim["imperfections"] == {"seed": 1}
    assert claim["reference_samples_url"] == f"/api/references/{ref}/samples?rate=1000&format=npz"
    token = claim["lease_token"]
    assert lab.get_run(run["id"])["state"] == "claimed"

    # completing a run that never started is refused, and nothing is written
    r = lab.upload(run["id"], token, "completed")
    assert r.status_code == 409 and "never started" in r.text
    assert lab.get_run(run["id"])["has_result"] is False

    assert lab.start(run["id"], token).json()["state"] == "running"
    assert lab.start(run["id"], token).status_code == 200  # idempotent
    hb = lab.heartbeat(
        run["id"], token, fraction=0.25, elapsed_s=0.5, eta_s=1.5, metrics={"rmse_front_m": 0.002}
    )
    assert hb.status_code == 200 and hb.json()["abort_requested"] is False
    seen = lab.get_run(run["id"])
    assert seen["progress"] == {
        "fraction": 0.25,
        "elapsed_s": 0.5,
        "eta_s": 1.5,
        "metrics": {"rmse_front_m": 0.002},
    }
    assert lab.upload(run["id"], token, "completed").status_code == 200

    done = lab.get_run(run["id"])
    ts = done["timestamps"]
    assert done["state"] == "completed" and done["has_result"] and done["lease_expires_at"] is None
    assert ts["created_at"] <= ts["claimed_at"] <= ts["started_at"] <= ts["finished_at"]
    assert done["traceability"]["worker_id"] == worker
    assert done["traceability"]["worker_software_version"] == "t"
    # a finished run cannot be started, heartbeated or aborted
    assert lab.start(run["id"], token).status_code == 409
    assert lab.heartbeat(run["id"], token).status_code == 409
    r = client.post(f"/api/runs/{run['id']}/abort")
    assert r.status_code == 409 and "completed" in r.text


def test_abort_queued_and_running(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    ref = make_reference()
    queued = lab.run(rig["id"], ref)
    r = client.post(f"/api/runs/{queued['id']}/abort")
    assert r.status_code == 200 and r.json()["state"] == "aborted"
    assert r.json()["terminal_reason"] == "aborted by operator"

    running = lab.run(rig["id"], ref)
    worker = lab.register()
    claim = lab.claim(worker)
    assert claim["run"]["id"] == running["id"]
    token = claim["lease_token"]
    lab.start(running["id"], token)
    r = client.post(f"/api/runs/{running['id']}/abort")
    assert r.status_code == 200 and r.json()["state"] == "running" and r.json()["abort_requested"]
    assert lab.heartbeat(running["id"], token).json()["abort_requested"] is True
    assert lab.upload(running["id"], token, "aborted").status_code == 200
    final = lab.get_run(running["id"])
    assert final["state"] == "aborted" and final["terminal_reason"] == "aborted by operator"


def test_envelope_pre_check_refuses_with_reasons(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    v_max = rig["limits"]["max_velocity_m_s"]  # derived from the default plant's valve and areas
    a_max = rig["limits"]["max_acceleration_m_s2"]
    cases = {
        "stroke": make_reference(x_max_m=0.122),  # beyond 125 mm - 5 mm margin
        "velocity": make_reference(v_m_s=1.2 * v_max),
        "acceleration": make_reference(a_m_s2=1.5 * a_max),
    }
    for what, ref in cases.items():
        r = client.post("/api/runs", json={"rig_id": rig["id"], "reference_id": ref})
        assert r.status_code == 422, what
        assert what in r.json()["detail"] or (what == "stroke" and "stroke with margin" in r.json()["detail"])
    ok = make_reference(v_m_s=0.6 * v_max)
    # tightening is fine, loosening is refused, and tightening below the reference's peak is refused
    lab.run(rig["id"], ok, limits={"following_error_m": 0.01})
    r = client.post(
        "/api/runs", json={"rig_id": rig["id"], "reference_id": ok, "limits": {"max_velocity_m_s": 1.0}}
    )
    assert r.status_code == 422 and "loosen" in r.json()["detail"]
    r = client.post(
        "/api/runs", json={"rig_id": rig["id"], "reference_id": ok, "limits": {"max_velocity_m_s": 0.1}}
    )
    assert r.status_code == 422 and "peak velocity" in r.json()["detail"]
    assert client.post("/api/runs", json={"rig_id": rig["id"], "reference_id": 9999}).status_code == 404
    assert client.post("/api/runs", json={"rig_id": 9999, "reference_id": ok}).status_code == 404
    bad_gain = {"rig_id": rig["id"], "reference_id": ok, "controller": {"kind": "lqr"}}
    assert client.post("/api/runs", json=bad_gain).status_code == 422


def test_list_filters_and_pagination(client) -> None:
    lab = Lab(client)
    a, b = lab.rig("sim-a"), lab.rig("sim-b")
    ref = make_reference()
    ids_a = [lab.run(a["id"], ref)["id"] for _ in range(3)]
    lab.run(b["id"], ref)
    client.post(f"/api/runs/{ids_a[0]}/abort")
    page = client.get("/api/runs", params={"rig_id": a["id"], "limit": 2}).json()
    assert page["total"] == 3 and [r["id"] for r in page["items"]] == sorted(ids_a, reverse=True)[:2]
    page2 = client.get("/api/runs", params={"rig_id": a["id"], "limit": 2, "offset": 2}).json()
    assert [r["id"] for r in page2["items"]] == [ids_a[0]]
    assert client.get("/api/runs", params={"state": "aborted"}).json()["total"] == 1
    assert client.get("/api/runs", params={"state": "queued"}).json()["total"] == 3
    assert client.get("/api/runs", params={"state": "nonsense"}).status_code == 422
    assert client.get("/api/runs/424242").status_code == 404


def test_default_controller_is_the_worker_default_and_pid_dp_is_a_choice(client) -> None:
    # the server's default is the worker's presets.DEFAULT (backstepping: the best on the fresh held-out
    # rigs with no limit cycle there, benchmarks/robustness.py); pid-dp is the industrial baseline
    from rig_worker.controllers.presets import DEFAULT

    lab = Lab(client)
    rig = lab.rig("sim-1")
    ref = make_reference(duration_s=2.0)
    default = lab.run(rig["id"], ref)
    assert default["controller"]["kind"] == DEFAULT == "backstepping"
    dp = lab.run(rig["id"], ref, controller={"kind": "pid-dp"})
    assert dp["controller"]["kind"] == "pid-dp"
    worker = lab.register()
    kinds = {lab.claim(worker)["controller"]["kind"] for _ in range(2)}
    assert kinds == {DEFAULT, "pid-dp"}
