"""The attacks of issue 15, each refused: what an anonymous caller, a web page on a lab PC, a rogue
worker or a too-junior user could do before access control, and may not now."""

from __future__ import annotations

import json

import pytest

from tests.auth_support import role_headers, worker_headers
from tests.server.runs.lab import Lab, make_recording, make_reference

LOOSE_LIMITS = {
    "following_error_m": 10.0,
    "pressure_max_pa": 1e10,
    "stroke_margin_m": 0.0,
    "max_velocity_m_s": 100.0,
}


@pytest.fixture
def lab(client) -> Lab:
    return Lab(client)


def test_anonymous_and_engineers_cannot_start_runs_on_the_physical_rig(client, anon_client, lab) -> None:
    rig = lab.rig("bench", kind="udp")
    ref = make_reference()
    body = {"rig_id": rig["id"], "reference_id": ref}
    assert anon_client.post("/api/runs", json=body).status_code == 401
    assert anon_client.post("/api/runs", json=body, headers=role_headers("viewer")).status_code == 403
    r = anon_client.post("/api/runs", json=body, headers=role_headers("engineer"))
    assert r.status_code == 403 and "only an operator" in r.json()["detail"]
    campaign = {"name": "night", "rig_id": rig["id"], "blocks": [{"reference_id": ref, "repetitions": 1}]}
    assert (
        anon_client.post("/api/campaigns", json=campaign, headers=role_headers("engineer")).status_code == 403
    )
    assert client.get("/api/runs").json()["total"] == 0  # nothing was queued
    r = anon_client.post("/api/runs", json=body, headers=role_headers("operator"))
    assert r.status_code == 201, r.text
    sim = lab.rig("sim-1")  # engineers do run simulated rigs
    r = anon_client.post("/api/runs", json={**body, "rig_id": sim["id"]}, headers=role_headers("engineer"))
    assert r.status_code == 201, r.text


def test_only_an_admin_changes_rig_limits_and_link(client, anon_client, lab) -> None:
    rig = lab.rig("bench", kind="udp")
    patch = {"limits": LOOSE_LIMITS, "link_address": "10.6.6.6:9000"}
    assert anon_client.patch(f"/api/rigs/{rig['id']}", json=patch).status_code == 401
    for role in ("viewer", "engineer", "operator"):
        r = anon_client.patch(f"/api/rigs/{rig['id']}", json=patch, headers=role_headers(role))
        assert r.status_code == 403, (role, r.text)
    after = client.get(f"/api/rigs/{rig['id']}").json()
    assert after["limits"] == rig["limits"] and after["link_address"] == rig["link_address"]
    run = anon_client.post(
        "/api/runs",
        json={"rig_id": rig["id"], "reference_id": make_reference()},
        headers=role_headers("operator"),
    ).json()
    assert run["limits"]["following_error_m"] == rig["limits"]["following_error_m"]  # not inherited
    assert run["limits"]["pressure_max_pa"] == rig["limits"]["pressure_max_pa"]


def test_a_rogue_worker_cannot_register_claim_or_report_for_another_rig(client, anon_client, lab) -> None:
    bench = lab.rig("bench", kind="udp")
    run = lab.run(bench["id"], make_reference())  # the admin client is an operator too
    rogue = worker_headers("sim-rogue")
    body = {"rig_name": "bench", "rig_kind": "udp", "hostname": "evil", "pid": 1}
    r = anon_client.post("/api/workers/register", json=body)
    assert r.status_code == 401
    r = anon_client.post("/api/workers/register", json=body, headers=rogue)
    assert r.status_code == 403 and "sim-rogue" in r.json()["detail"]
    for human in ("admin", "operator"):  # people never speak the worker protocol
        assert (
            anon_client.post("/api/workers/register", json=body, headers=role_headers(human)).status_code
            == 403
        )
    worker_id = lab.register("bench", "udp")  # the real worker
    assert anon_client.post(f"/api/workers/{worker_id}/claim", headers=rogue).status_code == 403
    claim = lab.claim(worker_id)
    assert claim is not None and claim["run"]["id"] == run["id"]
    token = claim["lease_token"]
    meta = {"lease_token": token, "status": "completed", "reason": None, "safety_events": []}
    files = {"recording": ("r.npz", make_recording().to_npz_bytes(), "application/octet-stream")}
    for who in (rogue, role_headers("admin"), {}):
        r = anon_client.post(
            f"/api/runs/{run['id']}/result", data={"meta": json.dumps(meta)}, files=files, headers=who
        )
        assert r.status_code in (401, 403), r.text
        for action in ("start", "heartbeat", "release"):
            r = anon_client.post(f"/api/runs/{run['id']}/{action}", json={"lease_token": token}, headers=who)
            assert r.status_code in (401, 403), (action, r.text)
    assert lab.get_run(run["id"])["state"] == "claimed"  # nothing forged
    assert lab.start(run["id"], token).status_code == 200  # the real worker goes on
    assert lab.upload(run["id"], token).status_code == 200


def test_anonymous_and_viewers_cannot_delete(client, anon_client) -> None:
    from tests.server.fits.recording_helpers import upload_recording

    recording_id = upload_recording(client)
    assert anon_client.delete(f"/api/recordings/{recording_id}").status_code == 401
    assert (
        anon_client.delete(f"/api/recordings/{recording_id}", headers=role_headers("viewer")).status_code
        == 403
    )
    assert client.get(f"/api/recordings/{recording_id}").status_code == 200
    assert (
        anon_client.delete(f"/api/recordings/{recording_id}", headers=role_headers("engineer")).status_code
        == 204
    )


def test_anyone_signed_in_may_abort_but_not_anonymously(client, anon_client, lab) -> None:
    run = lab.run(lab.rig("bench", kind="udp")["id"], make_reference())
    assert anon_client.post(f"/api/runs/{run['id']}/abort").status_code == 401
    r = anon_client.post(f"/api/runs/{run['id']}/abort", headers=role_headers("viewer"))
    assert r.status_code == 200 and r.json()["state"] == "aborted"


def _sign_in(anon_client, name: str = "alice", role: str = "operator") -> str:
    """Create `name` with a password (as admin) and sign in through the API; returns the CSRF token."""
    body = {"name": name, "role": role, "password": "correct horse battery"}
    assert anon_client.post("/api/users", json=body, headers=role_headers("admin")).status_code == 201
    r = anon_client.post("/api/auth/login", json={"username": name, "password": "correct horse battery"})
    assert r.status_code == 200, r.text
    return str(r.json()["csrf_token"])


def test_cross_origin_form_posts_are_refused_even_when_signed_in(client, anon_client, lab) -> None:
    """A web page elsewhere posting a form (abort, campaign cancel, multipart upload) with the lab
    browser's cookies: refused by Origin, and without the CSRF header also by the session check."""
    rig = lab.rig("sim-1")
    run = lab.run(rig["id"], make_reference())
    csrf = _sign_in(anon_client)
    evil = {"Origin": "http://evil.example", "Content-Type": "application/x-www-form-urlencoded"}
    assert anon_client.post(f"/api/runs/{run['id']}/abort", content=b"x=1", headers=evil).status_code == 403
    campaign = client.post(
        "/api/campaigns",
        json={
            "name": "c",
            "rig_id": rig["id"],
            "blocks": [{"reference_id": make_reference(), "repetitions": 1}],
        },
    ).json()
    assert anon_client.post(f"/api/campaigns/{campaign['id']}/cancel", headers=evil).status_code == 403
    files = {"file": ("r.csv", b"t,x\n0,1\n1,2\n", "text/csv")}
    r = anon_client.post("/api/recordings", files=files, headers={"Origin": "http://evil.example"})
    assert r.status_code == 403
    r = anon_client.post(f"/api/runs/{run['id']}/abort", headers={"Sec-Fetch-Site": "cross-site"})
    assert r.status_code == 403
    # same origin, but no CSRF header (a form cannot set one): refused by the session check
    r = anon_client.post(f"/api/runs/{run['id']}/abort", headers={"Origin": "http://testserver"})
    assert r.status_code == 403 and "CSRF" in r.json()["detail"]
    assert lab.get_run(run["id"])["state"] == "queued"
    r = anon_client.post(
        f"/api/runs/{run['id']}/abort", headers={"Origin": "http://testserver", "X-CSRF-Token": csrf}
    )
    assert r.status_code == 200 and r.json()["state"] == "aborted"


def test_a_foreign_host_header_is_refused(anon_client) -> None:
    for host in ("evil.example", "rebind.attacker.test:8000", "10.0.0.5"):
        r = anon_client.get("/api/health", headers={"Host": host})
        assert r.status_code == 400 and "ROADLAB_ALLOWED_HOSTS" in r.json()["detail"], host
    for host in ("localhost:8000", "127.0.0.1", "[::1]:8000", "testserver"):
        assert anon_client.get("/api/health", headers={"Host": host}).status_code == 200, host


def test_cors_is_closed_unless_configured(anon_client) -> None:
    preflight = {"Origin": "http://dash.example", "Access-Control-Request-Method": "POST"}
    r = anon_client.options("/api/runs", headers=preflight)
    assert "access-control-allow-origin" not in r.headers
    r = anon_client.get("/api/health", headers={"Origin": "http://dash.example"})
    assert "access-control-allow-origin" not in r.headers


def test_cors_opens_for_configured_origins_only(monkeypatch, database_url) -> None:
    from fastapi.testclient import TestClient

    from server.config import get_settings
    from server.main import create_app
    from server.migrate import upgrade

    monkeypatch.setenv("ROADLAB_CORS_ORIGINS", "http://dash.example")
    get_settings.cache_clear()
    upgrade(database_url)
    c = TestClient(create_app())
    preflight = {"Access-Control-Request-Method": "POST", "Access-Control-Request-Headers": "authorization"}
    r = c.options("/api/runs", headers={"Origin": "http://dash.example", **preflight})
    assert r.headers.get("access-control-allow-origin") == "http://dash.example"
    assert "access-control-allow-credentials" not in r.headers  # tokens, never the browser's cookies
    r = c.options("/api/runs", headers={"Origin": "http://evil.example", **preflight})
    assert "access-control-allow-origin" not in r.headers
    r = c.post("/api/runs/1/abort", headers={"Origin": "http://dash.example", **role_headers("viewer")})
    assert r.status_code == 404  # admitted (no such run), not refused as cross-origin
