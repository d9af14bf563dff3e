"""Campaigns: strict block order, duration blocks, progress/ETA, pause/resume/cancel, pause on failure,
retries inside a campaign, fair share between campaigns."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

from rig_worker.controllers.presets import DEFAULT as DEFAULT_CONTROLLER
from server.db import utcnow
from tests.server.runs.lab import Lab, make_reference
from tests.server.runs.test_leases_and_retries import reap_at


def _campaign(client, rig_id: int, blocks: list[dict], **fields) -> dict:
    r = client.post(
        "/api/campaigns", json={"name": "durability", "rig_id": rig_id, "blocks": blocks, **fields}
    )
    assert r.status_code == 201, r.text
    return r.json()


def _get(client, campaign_id: int) -> dict:
    return client.get(f"/api/campaigns/{campaign_id}").json()


def test_blocks_execute_in_order_and_complete(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    cobble, paving = make_reference(duration_s=3.0), make_reference(duration_s=4.0)
    camp = _campaign(
        client,
        rig["id"],
        [
            {"reference_id": cobble, "repetitions": 2, "controller": {"kind": "pid-dp"}},
            {"reference_id": paving, "duration_s": 10.0},  # ceil(10 / 4) = 3 repetitions, default controller
        ],
    )
    assert [b["repetitions"] for b in camp["blocks"]] == [2, 3]
    p = camp["progress"]
    assert (p["runs_total"], p["runs_completed"], p["eta_s"]) == (5, 0, 2 * 3.0 + 3 * 4.0)
    assert camp["state"] == "active" and p["expected_finish_at"] is not None

    workers = [lab.register(), lab.register()]  # a pool: the campaign still runs one at a time
    first = lab.claim(workers[0])
    assert lab.claim(workers[1]) is None  # at most one run of a campaign in flight
    lab.start(first["run"]["id"], first["lease_token"])
    lab.heartbeat(first["run"]["id"], first["lease_token"], fraction=0.5, elapsed_s=1.5, eta_s=1.5)
    running = _get(client, camp["id"])
    assert running["progress"]["eta_s"] == 1.5 + 3.0 + 3 * 4.0  # half of the current run left
    assert running["progress"]["current_block_position"] == 0
    assert lab.upload(first["run"]["id"], first["lease_token"]).status_code == 200
    order = [(first["run"]["reference_id"], first["run"]["repetition"], first["run"]["controller"]["kind"])]

    mid = _get(client, camp["id"])
    assert mid["progress"]["runs_completed"] == 1
    assert mid["progress"]["eta_s"] == 3.0 + 3 * 4.0
    for i in range(4):
        claim = lab.execute_next(workers[i % 2])
        assert claim is not None
        order.append(
            (claim["run"]["reference_id"], claim["run"]["repetition"], claim["run"]["controller"]["kind"])
        )
    assert order == [
        (cobble, 1, "pid-dp"),
        (cobble, 2, "pid-dp"),
        (paving, 1, DEFAULT_CONTROLLER),
        (paving, 2, DEFAULT_CONTROLLER),
        (paving, 3, DEFAULT_CONTROLLER),
    ]
    assert lab.claim(workers[0]) is None
    done = _get(client, camp["id"])
    assert done["state"] == "completed" and done["finished_at"] is not None
    assert done["progress"]["fraction"] == 1.0 and done["progress"]["eta_s"] == 0.0
    assert [b["completed"] for b in done["blocks"]] == [2, 3]
    assert client.post(f"/api/campaigns/{camp['id']}/pause").status_code == 409


def test_pause_resume_cancel(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    ref = make_reference()
    worker = lab.register()
    camp = _campaign(client, rig["id"], [{"reference_id": ref, "repetitions": 3}])
    r = client.post(f"/api/campaigns/{camp['id']}/pause", json={"reason": "oil change"})
    assert r.status_code == 200 and r.json()["state"] == "paused" and r.json()["pause_reason"] == "oil change"
    assert r.json()["progress"]["expected_finish_at"] is None
    assert lab.claim(worker) is None  # its queued run is held
    assert client.post(f"/api/campaigns/{camp['id']}/resume").json()["state"] == "active"
    running = lab.claim(worker)
    assert running is not None
    lab.start(running["run"]["id"], running["lease_token"])
    # pausing while a run is in flight lets it finish, but nothing new is materialised
    client.post(f"/api/campaigns/{camp['id']}/pause")
    assert lab.upload(running["run"]["id"], running["lease_token"]).status_code == 200
    assert lab.claim(worker) is None
    assert _get(client, camp["id"])["progress"]["runs_completed"] == 1
    client.post(f"/api/campaigns/{camp['id']}/resume")
    second = lab.claim(worker)
    assert second is not None and second["run"]["repetition"] == 2
    lab.start(second["run"]["id"], second["lease_token"])
    # cancel: the running run is asked to abort (fade out), the campaign stops
    r = client.post(f"/api/campaigns/{camp['id']}/cancel")
    assert r.status_code == 200 and r.json()["state"] == "cancelled"
    hb = lab.heartbeat(second["run"]["id"], second["lease_token"])
    assert hb.json()["abort_requested"] is True
    assert lab.upload(second["run"]["id"], second["lease_token"], "aborted").status_code == 200
    assert lab.claim(worker) is None
    final = _get(client, camp["id"])
    assert final["state"] == "cancelled" and final["progress"]["runs_completed"] == 1
    assert client.post(f"/api/campaigns/{camp['id']}/resume").status_code == 409
    assert client.post(f"/api/campaigns/{camp['id']}/cancel").status_code == 409


def test_cancel_aborts_queued_run(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    camp = _campaign(client, rig["id"], [{"reference_id": make_reference(), "repetitions": 2}])
    run_id = camp["progress"]["current_run_id"]
    client.post(f"/api/campaigns/{camp['id']}/cancel")
    run = lab.get_run(run_id)
    assert run["state"] == "aborted" and run["terminal_reason"] == "campaign cancelled"


def test_failure_pauses_and_resume_repeats_the_repetition(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    ref = make_reference()
    worker = lab.register()
    camp = _campaign(client, rig["id"], [{"reference_id": ref, "repetitions": 2}])
    lab.execute_next(worker)  # repetition 1 completes
    claim = lab.execute_next(worker, status="failed")  # repetition 2 trips
    assert claim["run"]["repetition"] == 2
    paused = _get(client, camp["id"])
    assert paused["state"] == "paused"
    assert f"run {claim['run']['id']}" in paused["pause_reason"] and "failed: test" in paused["pause_reason"]
    assert paused["blocks"][0]["unsuccessful"] == 1
    assert lab.claim(worker) is None  # not racing on
    client.post(f"/api/campaigns/{camp['id']}/resume")
    again = lab.execute_next(worker)
    assert again["run"]["repetition"] == 2 and again["run"]["id"] != claim["run"]["id"]
    assert _get(client, camp["id"])["state"] == "completed"


def test_interrupted_sim_run_is_retried_inside_the_campaign(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    worker = lab.register()
    camp = _campaign(client, rig["id"], [{"reference_id": make_reference(), "repetitions": 1}])
    claim = lab.claim(worker)
    reap_at(utcnow() + timedelta(seconds=60))
    state = _get(client, camp["id"])
    assert state["state"] == "active"  # a retry is pending
    retry_id = lab.get_run(claim["run"]["id"])["retried_by_id"]
    retry = lab.get_run(retry_id)
    assert retry["campaign_id"] == camp["id"] and retry["repetition"] == 1 and retry["attempt"] == 2
    assert state["progress"]["current_run_id"] == retry_id


def test_interrupted_udp_run_pauses_the_campaign(client) -> None:
    lab = Lab(client)
    rig = lab.rig("bench", kind="udp")
    worker = lab.register("bench", "udp")
    camp = _campaign(client, rig["id"], [{"reference_id": make_reference(), "repetitions": 2}])
    claim = lab.claim(worker)
    reap_at(utcnow() + timedelta(seconds=60))
    state = _get(client, camp["id"])
    assert state["state"] == "paused"
    assert "interrupted: lease expired" in state["pause_reason"]
    assert lab.get_run(claim["run"]["id"])["retried_by_id"] is None
    assert lab.claim(worker) is None


def test_two_campaigns_share_a_rig_fairly_and_start_at_waits(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    ref = make_reference()
    worker = lab.register()
    a = _campaign(client, rig["id"], [{"reference_id": ref, "repetitions": 3}], name="A")
    b = _campaign(client, rig["id"], [{"reference_id": ref, "repetitions": 3}], name="B")
    later = (datetime.now(UTC) + timedelta(hours=2)).isoformat()
    c = _campaign(
        client, rig["id"], [{"reference_id": ref, "repetitions": 3}], name="C", start_at=later, priority=10
    )
    served = [lab.execute_next(worker)["run"]["campaign_id"] for _ in range(6)]
    assert served == [a["id"], b["id"]] * 3  # alternating, not A-A-A-B-B-B
    assert lab.claim(worker) is None  # C starts in two hours despite its priority
    assert _get(client, c["id"])["progress"]["runs_completed"] == 0


def test_priority_beats_fair_share(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    ref = make_reference()
    worker = lab.register()
    low = _campaign(client, rig["id"], [{"reference_id": ref, "repetitions": 2}], name="low")
    high = _campaign(client, rig["id"], [{"reference_id": ref, "repetitions": 2}], name="high", priority=5)
    served = [lab.execute_next(worker)["run"]["campaign_id"] for _ in range(4)]
    assert served == [high["id"], high["id"], low["id"], low["id"]]


def test_campaign_validation(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    ok, too_fast = make_reference(), make_reference(v_m_s=0.5)
    r = client.post(
        "/api/campaigns",
        json={
            "name": "x",
            "rig_id": rig["id"],
            "blocks": [{"reference_id": ok, "repetitions": 1}, {"reference_id": too_fast, "repetitions": 1}],
        },
    )
    assert r.status_code == 422 and r.json()["detail"].startswith("block 2:")
    both = {"reference_id": ok, "repetitions": 2, "duration_s": 10}
    assert (
        client.post("/api/campaigns", json={"name": "x", "rig_id": rig["id"], "blocks": [both]}).status_code
        == 422
    )
    assert (
        client.post("/api/campaigns", json={"name": "x", "rig_id": rig["id"], "blocks": []}).status_code
        == 422
    )
    naive = {
        "name": "x",
        "rig_id": rig["id"],
        "blocks": [{"reference_id": ok, "repetitions": 1}],
        "start_at": "2030-01-01T00:00:00",
    }
    assert client.post("/api/campaigns", json=naive).status_code == 422
    assert client.get("/api/campaigns").json()["total"] == 0  # nothing half-written
    assert client.get("/api/runs").json()["total"] == 0
    assert client.get("/api/campaigns/77").status_code == 404
