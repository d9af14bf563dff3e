"""Rig limits: loosened only by an admin, every change a version (who, when), a run records the
version it ran under and who set it. The audit log: who did what to which record, from where."""

from __future__ import annotations

import json

from tests.auth_support import role_headers, worker_headers
from tests.server.runs.lab import Lab, make_recording, make_reference


def _patch(anon_client, rig_id: int, role: str, body: dict):
    return anon_client.patch(f"/api/rigs/{rig_id}", json=body, headers=role_headers(role))


def test_operators_tighten_limits_only_admins_loosen_and_every_change_is_a_version(
    client, anon_client
) -> None:
    rig = Lab(client).rig("bench", kind="udp")
    assert rig["limits_version"] == 1 and rig["limits_set_by"].startswith("admin")
    limits = dict(rig["limits"])
    tighter = {**limits, "following_error_m": limits["following_error_m"] / 2, "stroke_margin_m": 0.01}
    r = _patch(anon_client, rig["id"], "operator", {"limits": tighter})
    assert r.status_code == 200, r.text
    assert r.json()["limits_version"] == 2 and r.json()["limits_set_by"].startswith("operator")
    looser = {**tighter, "pressure_max_pa": 1e10}
    r = _patch(anon_client, rig["id"], "operator", {"limits": looser})
    assert r.status_code == 403 and "pressure_max_pa" in r.json()["detail"]
    r = _patch(anon_client, rig["id"], "operator", {"link_address": "10.6.6.6:9000"})
    assert r.status_code == 403 and "link_address" in r.json()["detail"]
    assert _patch(anon_client, rig["id"], "engineer", {"limits": tighter}).status_code == 403
    r = _patch(anon_client, rig["id"], "admin", {"limits": looser})
    assert r.status_code == 200 and r.json()["limits_version"] == 3
    r = _patch(anon_client, rig["id"], "admin", {"description": "no limit change"})
    assert r.json()["limits_version"] == 3  # a version only when the limits change
    history = client.get(f"/api/rigs/{rig['id']}/limits").json()
    assert [v["version"] for v in history] == [3, 2, 1]
    assert history[0]["limits"]["pressure_max_pa"] == 1e10 and history[0]["set_by"].startswith("admin")
    assert history[1]["limits"]["following_error_m"] == tighter["following_error_m"]
    assert history[1]["set_by"].startswith("operator")


def test_a_run_records_the_limits_version_it_ran_under_and_who_set_it(client, anon_client) -> None:
    lab = Lab(client)
    rig = lab.rig("sim-1")
    tighter = {**rig["limits"], "following_error_m": 0.01}
    assert _patch(anon_client, rig["id"], "operator", {"limits": tighter}).status_code == 200
    r = anon_client.post(
        "/api/runs",
        json={"rig_id": rig["id"], "reference_id": make_reference()},
        headers=role_headers("engineer"),
    )
    assert r.status_code == 201, r.text
    trace = r.json()["traceability"]
    assert trace["limits_version"] == 2 and trace["limits_set_by"].startswith("operator")
    assert trace["created_by"].startswith("engineer") and r.json()["limits"]["following_error_m"] == 0.01
    # a later loosening does not touch the queued run
    _patch(anon_client, rig["id"], "admin", {"limits": {**tighter, "following_error_m": 0.05}})
    again = client.get(f"/api/runs/{r.json()['id']}").json()
    assert again["limits"]["following_error_m"] == 0.01 and again["traceability"]["limits_version"] == 2


def test_the_audit_log_names_who_did_what_to_which_record_from_where(client, anon_client) -> None:
    from tests.server.fits.recording_helpers import upload_recording

    lab = Lab(client)
    rig = lab.rig("sim-1")
    recording_id = upload_recording(client)
    run = lab.run(rig["id"], make_reference())
    worker_id = lab.register("sim-1")
    claim = lab.claim(worker_id)
    lab.start(run["id"], claim["lease_token"])
    assert lab.upload(run["id"], claim["lease_token"]).status_code == 200
    queued = lab.run(rig["id"], make_reference())
    assert (
        anon_client.post(f"/api/runs/{queued['id']}/abort", headers=role_headers("viewer")).status_code == 200
    )
    _patch(anon_client, rig["id"], "admin", {"limits": {**rig["limits"], "following_error_m": 0.01}})
    assert client.delete(f"/api/recordings/{recording_id}").status_code == 204

    events = client.get("/api/audit", params={"limit": 100}).json()["items"]
    seen = {(e["action"], e["target_type"], e["target_id"]) for e in events}
    for expected in [
        ("rig.create", "rig", rig["id"]),
        ("recording.upload", "recording", recording_id),
        ("run.create", "run", run["id"]),
        ("worker.register", "rig", rig["id"]),
        ("worker.claim", "run", run["id"]),
        ("run.start", "run", run["id"]),
        ("run.result", "run", run["id"]),
        ("run.abort", "run", queued["id"]),
        ("rig.update", "rig", rig["id"]),
        ("recording.delete", "recording", recording_id),
    ]:
        assert expected in seen, (expected, sorted(seen))
    by = {e["action"]: e for e in events}
    assert by["run.abort"]["actor"].startswith("viewer") and by["run.abort"]["role"] == "viewer"
    assert (
        by["run.result"]["actor"].startswith("worker:sim-1")
        and by["run.result"]["detail"]["status"] == "completed"
    )
    assert (
        by["rig.update"]["detail"]["limits_before"]["following_error_m"] == rig["limits"]["following_error_m"]
    )
    assert all(e["client"] == "testclient" for e in events)  # from where: the client's address
    only_runs = client.get("/api/audit", params={"action": "run", "target_id": run["id"]}).json()["items"]
    assert {e["action"] for e in only_runs} == {"run.create", "run.start", "run.result"}
    assert anon_client.get("/api/audit", headers=role_headers("operator")).status_code == 403
    assert anon_client.get("/api/audit", headers=worker_headers("sim-1")).status_code == 403


def test_a_refused_action_leaves_no_audit_row_and_results_are_audited_with_the_token(client) -> None:
    lab = Lab(client)
    rig = lab.rig("sim-1")
    run = lab.run(rig["id"], make_reference())
    claim = lab.claim(lab.register("sim-1"))
    meta = {"lease_token": "0" * 32, "status": "completed", "reason": None, "safety_events": []}
    files = {"recording": ("r.npz", make_recording().to_npz_bytes(), "application/octet-stream")}
    r = client.post(
        f"/api/runs/{run['id']}/result",
        data={"meta": json.dumps(meta)},
        files=files,
        headers=lab.run_headers(run["id"]),
    )
    assert r.status_code == 409  # wrong lease: refused, rolled back with its audit row
    actions = [e["action"] for e in client.get("/api/audit", params={"action": "run.result"}).json()["items"]]
    assert actions == [] and claim is not None
