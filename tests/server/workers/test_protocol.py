"""The worker protocol (docs/worker-protocol.md): registration, claim rules, heartbeat, fenced results."""

from __future__ import annotations

import json
import math
import time
from datetime import UTC, datetime, timedelta

import pytest
from sqlalchemy import func, select

from server.db import new_session
from server.runs.models import RunResult
from tests.auth_support import worker_headers
from tests.server.runs.lab import Lab, configure, make_recording, make_reference


def _results() -> int:
    session = new_session()
    try:
        return int(session.execute(select(func.count()).select_from(RunResult)).scalar_one())
    finally:
        session.close()


def test_register_creates_sim_rig_but_not_udp(client) -> None:
    r = client.post(
        "/api/workers/register",
        json={"rig_name": "sim-new", "rig_kind": "sim", "pid": 7},
        headers=worker_headers("sim-new"),
    )
    assert r.status_code == 201
    body = r.json()
    assert body["rig"]["name"] == "sim-new" and body["rig"]["kind"] == "sim"
    assert body["lease_seconds"] == 15.0 and body["heartbeat_interval_s"] == 1.0
    again = client.post(
        "/api/workers/register",
        json={"rig_name": "sim-new", "rig_kind": "sim"},
        headers=worker_headers("sim-new"),
    ).json()
    assert again["rig_id"] == body["rig_id"] and again["worker_id"] != body["worker_id"]

    r = client.post(
        "/api/workers/register",
        json={"rig_name": "bench-7", "rig_kind": "udp"},
        headers=worker_headers("bench-7"),
    )
    assert r.status_code == 404 and "POST /api/rigs" in r.json()["detail"]
    r = client.post(
        "/api/workers/register",
        json={"rig_name": "sim-new", "rig_kind": "udp"},
        headers=worker_headers("sim-new"),
    )
    assert r.status_code == 409
    assert client.post("/api/workers/999/claim", headers=worker_headers("sim-new")).status_code == 404


def test_claim_only_own_rig_priority_and_not_before(client) -> None:
    lab = Lab(client)
    a, b = lab.rig("sim-a"), lab.rig("sim-b")
    ref = make_reference()
    wa, wb = lab.register("sim-a"), lab.register("sim-b")
    assert lab.claim(wa) is None  # nothing queued: 204

    later = (datetime.now(UTC) + timedelta(hours=1)).isoformat()
    low = lab.run(a["id"], ref, priority=0)
    high = lab.run(a["id"], ref, priority=5)
    deferred = lab.run(a["id"], ref, priority=9, not_before=later)
    on_b = lab.run(b["id"], ref)
    assert [lab.claim(wa)["run"]["id"] for _ in range(2)] == [high["id"], low["id"]]
    assert lab.claim(wa) is None  # the deferred one is not due yet
    assert lab.get_run(deferred["id"])["state"] == "queued"
    assert lab.claim(wb)["run"]["id"] == on_b["id"]


def test_udp_rig_serves_one_run_at_a_time(client) -> None:
    lab = Lab(client)
    rig = lab.rig("bench", kind="udp")
    ref = make_reference()
    first, second = lab.run(rig["id"], ref), lab.run(rig["id"], ref)
    w1, w2 = lab.register("bench", "udp"), lab.register("bench", "udp")
    claim = lab.claim(w1)
    assert claim["run"]["id"] == first["id"]
    assert claim["plant"] is None
    assert lab.claim(w2) is None and lab.claim(w1) is None  # busy
    lab.start(first["id"], claim["lease_token"])
    assert lab.upload(first["id"], claim["lease_token"]).status_code == 200
    assert lab.claim(w2)["run"]["id"] == second["id"]


def test_sim_pool_serves_several_runs_at_once(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    ref = make_reference()
    runs = [lab.run(rig["id"], ref)["id"] for _ in range(3)]
    workers = [lab.register() for _ in range(3)]
    assert sorted(lab.claim(w)["run"]["id"] for w in workers) == runs


def test_heartbeat_extends_lease_and_rejects_wrong_token(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    run = lab.run(rig["id"], make_reference())
    claim = lab.claim(lab.register())
    token = claim["lease_token"]
    first = datetime.fromisoformat(claim["lease_expires_at"])
    time.sleep(0.01)
    hb = lab.heartbeat(run["id"], token, fraction=0.1, elapsed_s=0.1)
    assert hb.status_code == 200 and datetime.fromisoformat(hb.json()["lease_expires_at"]) > first
    r = lab.heartbeat(run["id"], "0" * 32)
    assert r.status_code == 409 and "token" in r.json()["detail"]
    assert lab.start(run["id"], "0" * 32).status_code == 409
    r = lab.upload(run["id"], "0" * 32, "failed")
    assert r.status_code == 409 and _results() == 0
    bad_progress = client.post(
        f"/api/runs/{run['id']}/heartbeat",
        json={"lease_token": token, "progress": {"fraction": 2}},
        headers=lab.run_headers(run["id"]),
    )
    assert bad_progress.status_code == 422


def test_result_validation_writes_nothing(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    run = lab.run(rig["id"], make_reference())
    claim = lab.claim(lab.register())
    token = claim["lease_token"]
    lab.start(run["id"], token)
    r = lab.upload(run["id"], token, recording=b"not an npz")
    assert r.status_code == 422 and "recording" in r.json()["detail"]
    r = client.post(
        f"/api/runs/{run['id']}/result",
        data={"meta": "{not json"},
        files={"recording": ("r.npz", make_recording().to_npz_bytes(), "application/octet-stream")},
        headers=lab.run_headers(run["id"]),
    )
    assert r.status_code == 422 and "JSON" in r.json()["detail"]
    r = client.post(
        f"/api/runs/{run['id']}/result",
        data={"meta": '{"lease_token": "x", "status": "done"}'},
        files={"recording": ("r.npz", b"", "application/octet-stream")},
        headers=lab.run_headers(run["id"]),
    )
    assert r.status_code == 422 and "status" in r.json()["detail"]
    assert _results() == 0 and lab.get_run(run["id"])["state"] == "running"
    # then the real upload goes through, and re-sending it is idempotent
    rec = make_recording()
    assert lab.upload(run["id"], token, recording=rec).json()["duplicate"] is False
    again = lab.upload(run["id"], token, recording=rec)
    assert again.status_code == 200 and again.json()["duplicate"] is True
    different = lab.upload(run["id"], token, recording=make_recording(error_amp_m=2e-3))
    assert different.status_code == 409 and _results() == 1


def test_failed_before_start_with_empty_recording(client) -> None:
    """A pre-flight refusal uploads `failed` with no samples from `claimed`."""
    from tests.server.runs.lab import make_recording as mk

    lab = Lab(client)
    rig = lab.rig()
    run = lab.run(rig["id"], make_reference())
    claim = lab.claim(lab.register())
    r = lab.upload(
        run["id"], claim["lease_token"], "failed", recording=mk(n=0), reason="pre-flight refused: x"
    )
    assert r.status_code == 200, r.text
    got = lab.get_run(run["id"])
    assert got["state"] == "failed" and got["terminal_reason"] == "pre-flight refused: x"
    report = client.get(f"/api/runs/{run['id']}/report").json()
    assert report["actuators"] is None and "no tracking metrics" in report["notes"][0]


@pytest.fixture
def short_lease(monkeypatch: pytest.MonkeyPatch) -> None:
    configure(monkeypatch, lease_seconds=0.4, reaper_interval_s=0.05, retry_backoff_s=0.01)


@pytest.mark.serial  # a lease of seconds on the wall clock
def test_late_result_after_expiry_is_rejected_and_nothing_written(short_lease, client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    run = lab.run(rig["id"], make_reference())
    claim = lab.claim(lab.register())
    token = claim["lease_token"]
    lab.start(run["id"], token)
    time.sleep(0.7)  # the worker is "SIGSTOPped" past its lease
    r = lab.upload(run["id"], token)
    assert r.status_code == 409
    assert _results() == 0
    got = lab.get_run(run["id"])
    assert got["state"] == "interrupted" and got["terminal_reason"] == "lease expired (worker lost)"
    assert got["has_result"] is False
    assert lab.heartbeat(run["id"], token).status_code == 409


def test_non_finite_live_metrics_are_stored_as_null(client) -> None:
    lab = Lab(client)
    run = lab.run(lab.rig()["id"], make_reference())
    claim = lab.claim(lab.register())
    token = claim["lease_token"]
    lab.start(run["id"], token)
    body = json.dumps(
        {"lease_token": token, "progress": {"fraction": 0.5, "metrics": {"rmse_m": math.nan, "n": 3}}}
    )
    r = client.post(
        f"/api/runs/{run['id']}/heartbeat",
        content=body,
        headers={"content-type": "application/json", **lab.run_headers(run["id"])},
    )
    assert r.status_code == 200, r.text
    assert lab.get_run(run["id"])["progress"]["metrics"] == {"rmse_m": None, "n": 3}
    nan_fraction = body.replace('"fraction": 0.5', '"fraction": NaN')
    assert nan_fraction != body
    r = client.post(
        f"/api/runs/{run['id']}/heartbeat",
        content=nan_fraction,
        headers={"content-type": "application/json", **lab.run_headers(run["id"])},
    )
    assert r.status_code == 422


def test_register_refuses_a_blank_rig_name_and_strips_the_others(client) -> None:
    for blank in ("\t", "   ", "\n "):
        r = client.post(
            "/api/workers/register",
            json={"rig_name": blank, "rig_kind": "sim"},
            headers=worker_headers("sim-x"),
        )
        assert r.status_code == 422 and "rig_name" in r.text, blank
    r = client.post(
        "/api/workers/register",
        json={"rig_name": "  sim-padded ", "rig_kind": "sim"},
        headers=worker_headers("sim-padded"),
    )
    assert r.status_code == 201 and r.json()["rig"]["name"] == "sim-padded"
    assert client.get("/api/rigs").json()["total"] == 1


@pytest.fixture
def small_decoded_cap(monkeypatch: pytest.MonkeyPatch) -> None:
    configure(monkeypatch, max_decoded_bytes=2**20)


def test_result_decoding_past_the_cap_is_413_and_writes_nothing(small_decoded_cap, client) -> None:
    """The cap counts what the npz decodes to (float64), not the upload's size: a few KB of deflated
    zeros that inflate past ROADLAB_MAX_DECODED_BYTES are refused before any array is read."""
    lab = Lab(client)
    run = lab.run(lab.rig()["id"], make_reference())
    token = lab.claim(lab.register())["lease_token"]
    lab.start(run["id"], token)
    big = make_recording(n=20_000)  # ~20 float64 per tick: 3 MiB decoded
    data = big.to_npz_bytes()
    assert len(data) < 2**20
    r = lab.upload(run["id"], token, recording=big)
    assert r.status_code == 413, r.text
    assert "ROADLAB_MAX_DECODED_BYTES" in r.json()["detail"]
    assert _results() == 0 and lab.get_run(run["id"])["state"] == "running"
    assert lab.upload(run["id"], token, recording=make_recording(n=2000)).status_code == 200


@pytest.fixture
def two_second_lease(monkeypatch: pytest.MonkeyPatch) -> None:
    configure(monkeypatch, lease_seconds=2.0, reaper_interval_s=0.05, retry_backoff_s=0.01)


@pytest.mark.serial  # a lease of seconds on the wall clock
def test_repeat_of_a_stored_upload_after_the_lease_passed_is_confirmed(two_second_lease, client) -> None:
    """Issue 15: a worker whose upload timed out retries; if the first attempt was stored, the repeat
    (same lease token, same content) is confirmed as `duplicate` even once the lease has passed, and
    the run stays completed: never interrupted, never re-run."""
    lab = Lab(client)
    run = lab.run(lab.rig()["id"], make_reference())
    token = lab.claim(lab.register())["lease_token"]
    lab.start(run["id"], token)
    rec = make_recording()
    assert lab.upload(run["id"], token, recording=rec).json()["duplicate"] is False
    time.sleep(2.5)  # past the 2 s lease; the reaper runs every 0.05 s
    again = lab.upload(run["id"], token, recording=rec)
    assert again.status_code == 200 and again.json()["duplicate"] is True, again.text
    got = lab.get_run(run["id"])
    assert got["state"] == "completed" and got["attempt"] == 1
    assert _results() == 1
    assert client.get("/api/runs", params={"limit": 500}).json()["total"] == 1  # no retry queued


def test_a_claim_whose_run_row_vanished_meanwhile_is_409_and_claims_nothing(client, monkeypatch) -> None:
    """The run the claim UPDATE picked is deleted before the claim finishes (a restore, an admin's
    SQL): 409 with the reason, and the claim is rolled back. Before: 404 "run N not found" (which a
    worker takes for "register again") or, with the row in the session's identity map, a 500
    (StaleDataError on the flush)."""
    from sqlalchemy import delete

    from server.runs import repository as runs_repository
    from server.runs.models import Run

    lab = Lab(client)
    rig = lab.rig("sim-vanish")
    ref = make_reference()
    run = lab.run(rig["id"], ref)
    worker_id = lab.register("sim-vanish")
    original = runs_repository.claim_next_run

    def claim_then_vanish(session, *args, **kwargs):  # type: ignore[no-untyped-def]
        run_id = original(session, *args, **kwargs)
        assert run_id == run["id"]
        session.get(Run, run_id)  # in the identity map, as a stale copy
        session.execute(delete(Run).where(Run.id == run_id).execution_options(synchronize_session=False))
        return run_id

    monkeypatch.setattr(runs_repository, "claim_next_run", claim_then_vanish)
    r = client.post(f"/api/workers/{worker_id}/claim", headers=lab.worker_headers("sim-vanish"))
    assert r.status_code == 409, r.text
    assert "deleted while this worker claimed it" in r.json()["detail"]
    monkeypatch.setattr(runs_repository, "claim_next_run", original)
    assert lab.get_run(run["id"])["state"] == "queued"  # rolled back: still there, not claimed
