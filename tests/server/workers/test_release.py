"""POST /api/runs/{id}/release: a claimed run that never started goes back to the queue, fenced by its
lease, without counting a retry; anything else is 409 and changes nothing."""

from __future__ import annotations

import time

import pytest
from sqlalchemy import func, select

from server.db import new_session
from server.runs.models import Run
from tests.server.runs.lab import Lab, configure, make_reference


def _run_rows() -> int:
    session = new_session()
    try:
        return int(session.execute(select(func.count()).select_from(Run)).scalar_one())
    finally:
        session.close()


def _release(lab: Lab, run_id: int, token: str):  # type: ignore[no-untyped-def]
    return lab.c.post(
        f"/api/runs/{run_id}/release", json={"lease_token": token}, headers=lab.run_headers(run_id)
    )


def test_release_requeues_without_a_retry_and_the_old_lease_is_dead(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    run = lab.run(rig["id"], make_reference())
    worker = lab.register()
    claim = lab.claim(worker)
    token = claim["lease_token"]
    assert lab.get_run(run["id"])["state"] == "claimed"

    r = _release(lab, run["id"], token)
    assert r.status_code == 200, r.text
    back = r.json()
    assert back["state"] == "queued" and back["attempt"] == 1 and back["retry_of_id"] is None
    assert back["lease_expires_at"] is None and back["terminal_reason"] is None
    assert back["timestamps"]["claimed_at"] is None and back["timestamps"]["finished_at"] is None
    assert back["traceability"]["worker_id"] is None
    assert _run_rows() == 1  # no retry row
    assert lab.get_run(run["id"]) == back

    # the released lease acts on nothing any more
    assert _release(lab, run["id"], token).status_code == 409
    assert lab.start(run["id"], token).status_code == 409
    assert lab.heartbeat(run["id"], token).status_code == 409
    assert lab.upload(run["id"], token, "aborted").status_code == 409

    # claimable again at once (another worker), and this time it runs to the end as attempt 1
    again = lab.claim(lab.register())
    assert again is not None and again["run"]["id"] == run["id"] and again["lease_token"] != token
    assert again["run"]["attempt"] == 1
    assert lab.start(run["id"], again["lease_token"]).status_code == 200
    assert lab.upload(run["id"], again["lease_token"]).status_code == 200
    done = lab.get_run(run["id"])
    assert done["state"] == "completed" and done["attempt"] == 1 and _run_rows() == 1


def test_a_released_run_keeps_its_place_in_the_queue(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    ref = make_reference()
    first, second = lab.run(rig["id"], ref), lab.run(rig["id"], ref)
    worker = lab.register()
    claim = lab.claim(worker)
    assert claim["run"]["id"] == first["id"]
    assert _release(lab, first["id"], claim["lease_token"]).status_code == 200
    assert lab.claim(worker)["run"]["id"] == first["id"]  # still ahead of the younger run
    assert lab.claim(worker)["run"]["id"] == second["id"]


def test_release_is_refused_once_started_or_with_another_token(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    run = lab.run(rig["id"], make_reference())
    claim = lab.claim(lab.register())
    token = claim["lease_token"]

    r = _release(lab, run["id"], "0" * 32)
    assert r.status_code == 409 and "token" in r.json()["detail"]
    assert lab.get_run(run["id"])["state"] == "claimed"

    assert lab.start(run["id"], token).status_code == 200
    r = _release(lab, run["id"], token)
    assert r.status_code == 409 and "never started" in r.json()["detail"]
    assert lab.get_run(run["id"])["state"] == "running"
    assert lab.heartbeat(run["id"], token).status_code == 200  # the lease survives the refusal

    headers = lab.run_headers(run["id"])
    assert (
        client.post("/api/runs/999999/release", json={"lease_token": token}, headers=headers).status_code
        == 404
    )
    assert client.post(f"/api/runs/{run['id']}/release", json={}, headers=headers).status_code == 422


def test_releasing_a_run_the_operator_aborted_ends_it_aborted(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    run = lab.run(rig["id"], make_reference())
    claim = lab.claim(lab.register())
    assert client.post(f"/api/runs/{run['id']}/abort").status_code == 200
    r = _release(lab, run["id"], claim["lease_token"])
    assert r.status_code == 200
    assert r.json()["state"] == "aborted" and "released" in r.json()["terminal_reason"]
    assert lab.claim(lab.register()) is None  # not back in the queue


def test_released_campaign_run_is_claimed_again_and_the_campaign_goes_on(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    ref = make_reference()
    campaign = client.post(
        "/api/campaigns",
        json={"name": "c", "rig_id": rig["id"], "blocks": [{"reference_id": ref, "repetitions": 2}]},
    ).json()
    worker = lab.register()
    claim = lab.claim(worker)
    assert claim["run"]["campaign_id"] == campaign["id"]
    assert _release(lab, claim["run"]["id"], claim["lease_token"]).status_code == 200
    state = client.get(f"/api/campaigns/{campaign['id']}").json()
    assert state["state"] == "active" and state["progress"]["runs_unsuccessful"] == 0
    assert lab.execute_next(worker)["run"]["id"] == claim["run"]["id"]
    assert lab.execute_next(worker) is not None  # repetition 2
    done = client.get(f"/api/campaigns/{campaign['id']}").json()
    assert done["state"] == "completed" and done["progress"]["runs_completed"] == 2


@pytest.fixture
def short_lease(monkeypatch: pytest.MonkeyPatch) -> None:
    configure(monkeypatch, lease_seconds=0.3, reaper_interval_s=0.05, retry_backoff_s=0.01)


@pytest.mark.serial  # a 0.3 s lease on the wall clock
def test_release_after_the_lease_expired_is_409(short_lease, client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    run = lab.run(rig["id"], make_reference())
    claim = lab.claim(lab.register())
    time.sleep(0.5)
    assert _release(lab, run["id"], claim["lease_token"]).status_code == 409
    assert lab.get_run(run["id"])["state"] == "interrupted"
