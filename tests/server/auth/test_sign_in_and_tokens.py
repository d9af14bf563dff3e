"""Browser sign-in (cookies, CSRF, rate limit, sign-out) and API tokens (hashed, scoped, revocable)."""

from __future__ import annotations

import pytest
from sqlalchemy import select

from server.db import new_session
from tests.auth_support import role_headers

PASSWORD = "correct horse battery"


@pytest.fixture(autouse=True)
def _fresh_limiter():
    from server.auth.ratelimit import limiter

    limiter.clear()
    yield
    limiter.clear()


def _user(client, name: str = "alice", role: str = "engineer", password: str | None = PASSWORD) -> dict:
    r = client.post("/api/users", json={"name": name, "role": role, "password": password})
    assert r.status_code == 201, r.text
    return r.json()


def test_sign_in_sets_strict_http_only_cookies_and_me_says_who(client, anon_client) -> None:
    _user(client)
    r = anon_client.post("/api/auth/login", json={"username": "alice", "password": PASSWORD})
    assert r.status_code == 200, r.text
    assert r.json()["user"] == "alice" and r.json()["role"] == "engineer" and r.json()["via"] == "session"
    cookies = r.headers.get_list("set-cookie")
    session = next(c for c in cookies if c.startswith("roadlab_session="))
    csrf = next(c for c in cookies if c.startswith("roadlab_csrf="))
    assert "HttpOnly" in session and "SameSite=strict" in session and "Path=/" in session
    assert "HttpOnly" not in csrf and "SameSite=strict" in csrf
    assert "Secure" not in session  # plain http on loopback; https gets Secure (next test)
    me = anon_client.get("/api/auth/me").json()
    assert me["user"] == "alice" and me["csrf_token"] == r.json()["csrf_token"]
    # the session id is stored only as a hash
    from server.auth.models import BrowserSession

    with new_session() as s:
        stored = s.scalars(select(BrowserSession.token_hash)).all()
    secret = session.split(";")[0].split("=", 1)[1]
    assert secret not in stored and len(stored) == 1


def test_over_https_the_cookies_are_secure(client) -> None:
    from fastapi.testclient import TestClient

    _user(client)
    https = TestClient(client.app, base_url="https://testserver")
    r = https.post("/api/auth/login", json={"username": "alice", "password": PASSWORD})
    assert r.status_code == 200
    assert all("Secure" in c for c in r.headers.get_list("set-cookie"))


def test_wrong_passwords_are_rate_limited_per_user_and_client(client, anon_client, monkeypatch) -> None:
    from server.config import get_settings

    monkeypatch.setenv("ROADLAB_LOGIN_MAX_FAILURES", "3")
    get_settings.cache_clear()
    _user(client)
    for _ in range(3):
        r = anon_client.post("/api/auth/login", json={"username": "alice", "password": "wrong password!"})
        assert r.status_code == 401 and r.json()["detail"] == "wrong user name or password"
    r = anon_client.post("/api/auth/login", json={"username": "alice", "password": PASSWORD})
    assert r.status_code == 429 and int(r.headers["retry-after"]) > 0  # even the right password waits
    # an unknown name answers exactly like a wrong password
    r = anon_client.post("/api/auth/login", json={"username": "nobody", "password": PASSWORD})
    assert r.status_code == 401 and r.json()["detail"] == "wrong user name or password"


def test_sign_out_ends_the_session_and_a_disabled_user_is_out_at_once(client, anon_client) -> None:
    user = _user(client, role="operator")
    csrf = anon_client.post("/api/auth/login", json={"username": "alice", "password": PASSWORD}).json()[
        "csrf_token"
    ]
    assert anon_client.get("/api/runs").status_code == 200
    assert anon_client.post("/api/auth/logout").status_code == 403  # CSRF header missing
    assert anon_client.post("/api/auth/logout", headers={"X-CSRF-Token": csrf}).status_code == 204
    assert anon_client.get("/api/runs").status_code == 401
    anon_client.post("/api/auth/login", json={"username": "alice", "password": PASSWORD})
    assert anon_client.get("/api/runs").status_code == 200
    assert client.patch(f"/api/users/{user['id']}", json={"active": False}).status_code == 200
    assert anon_client.get("/api/runs").status_code == 401
    r = anon_client.post("/api/auth/login", json={"username": "alice", "password": PASSWORD})
    assert r.status_code == 401


def test_tokens_are_shown_once_stored_hashed_scoped_and_revocable(client, anon_client) -> None:
    from server.auth.models import ApiToken

    _user(client, "bob", "operator", password=None)
    r = client.post("/api/tokens", json={"user": "bob", "role": "viewer", "name": "notebook"})
    assert r.status_code == 201, r.text
    token, token_id = r.json()["token"], r.json()["id"]
    headers = {"Authorization": f"Bearer {token}"}
    assert anon_client.get("/api/auth/me", headers=headers).json()["role"] == "viewer"
    assert anon_client.post("/api/rigs", json={"name": "x"}, headers=headers).status_code == 403
    listed = client.get("/api/tokens").json()["items"]
    assert all("token" not in t for t in listed) and any(t["id"] == token_id for t in listed)
    with new_session() as s:
        hashes = s.scalars(select(ApiToken.token_hash)).all()
    assert token not in hashes and all(len(h) == 64 for h in hashes)
    assert client.post(f"/api/tokens/{token_id}/revoke").status_code == 200
    assert anon_client.get("/api/auth/me", headers=headers).status_code == 401  # immediately


def test_a_token_is_at_most_its_owners_role_even_after_a_demotion(client, anon_client) -> None:
    user = _user(client, "carol", "operator", password=None)
    r = client.post("/api/tokens", json={"user": "carol", "role": "admin"})
    assert r.status_code == 422 and "at most its owner's" in r.json()["detail"]
    token = client.post("/api/tokens", json={"user": "carol"}).json()["token"]
    headers = {"Authorization": f"Bearer {token}"}
    assert anon_client.get("/api/auth/me", headers=headers).json()["role"] == "operator"
    client.patch(f"/api/users/{user['id']}", json={"role": "viewer"})
    assert anon_client.get("/api/auth/me", headers=headers).json()["role"] == "viewer"


def test_worker_tokens_are_bound_to_one_rig_and_owned_by_an_operator(client, anon_client) -> None:
    _user(client, "eve", "engineer", password=None)
    r = client.post("/api/tokens", json={"user": "eve", "rig": "sim-1"})
    assert r.status_code == 422 and "operator or admin" in r.json()["detail"]
    r = client.post("/api/tokens", json={"user": "admin", "role": "worker"})
    assert r.status_code == 422 and "bound to one rig" in r.json()["detail"]
    token = client.post("/api/tokens", json={"user": "admin", "rig": "sim-1"}).json()["token"]
    headers = {"Authorization": f"Bearer {token}"}
    me = anon_client.get("/api/auth/me", headers=headers).json()
    assert me["role"] == "worker" and me["rig_name"] == "sim-1"
    body = {"rig_name": "sim-1", "rig_kind": "sim"}
    assert anon_client.post("/api/workers/register", json=body, headers=headers).status_code == 201
    assert anon_client.post("/api/rigs", json={"name": "x"}, headers=headers).status_code == 403
    assert anon_client.get("/api/rigs", headers=headers).status_code == 200  # workers read


def test_users_need_a_real_password_and_unique_names(client) -> None:
    r = client.post("/api/users", json={"name": "dave", "role": "viewer", "password": "short"})
    assert r.status_code == 422 and "at least" in r.json()["detail"]
    _user(client, "dave", "viewer")
    r = client.post("/api/users", json={"name": "dave", "role": "viewer", "password": PASSWORD})
    assert r.status_code == 409
    assert client.post("/api/users", json={"name": "../x", "role": "viewer"}).status_code == 422
    assert client.get("/api/users", headers=role_headers("operator")).status_code == 403


def test_failed_sign_ins_are_audited_without_the_password_and_bounded(
    client, anon_client, monkeypatch
) -> None:
    from server.config import get_settings

    monkeypatch.setenv("ROADLAB_LOGIN_MAX_FAILURES", "2")
    get_settings.cache_clear()
    _user(client)
    for _ in range(2):
        r = anon_client.post("/api/auth/login", json={"username": "alice", "password": "wrong password 1!"})
        assert r.status_code == 401
    for _ in range(5):  # refused by the rate limit: one event for the first refusal, not five
        r = anon_client.post("/api/auth/login", json={"username": "alice", "password": "wrong password 2!"})
        assert r.status_code == 429
    events = client.get("/api/audit", params={"limit": 100}).json()["items"]
    failed = [e for e in events if e["action"] == "auth.login_failed"]
    refused = [e for e in events if e["action"] == "auth.login_refused"]
    assert len(failed) == 2 and len(refused) == 1, [e["action"] for e in events]
    for event in failed + refused:
        assert event["actor"] == "anonymous" and event["detail"]["user_name"] == "alice"
        assert event["client"]  # from where
    assert "wrong password" not in repr(events)
