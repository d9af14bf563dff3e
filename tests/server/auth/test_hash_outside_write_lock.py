"""Password hashing (argon2, tens of ms) never runs while the request holds SQLite's write lock.

Oracle: a second, independent sqlite3 connection tries BEGIN IMMEDIATE (no busy wait) at the moment
argon2 is called; it only succeeds when nobody holds the write lock."""

from __future__ import annotations

import sqlite3

import pytest

from server.auth import credentials
from server.config import get_settings

PASSWORD = "correct horse battery"
# SQLite only: PostgreSQL has no database-wide write lock to hold
pytestmark = pytest.mark.parametrize("migrated_database_url", ["sqlite"], indirect=True)


@pytest.fixture
def lock_seen_by_argon2(client, monkeypatch):
    """Calls of hash/verify, each with whether the database's write lock was held at that moment."""
    url = get_settings().resolved_database_url
    assert url.startswith("sqlite"), url
    path = url.split("///", 1)[1]
    seen: list[tuple[str, bool]] = []

    def write_locked() -> bool:
        probe = sqlite3.connect(path, timeout=0, isolation_level=None)
        try:
            probe.execute("BEGIN IMMEDIATE")
            probe.execute("ROLLBACK")
            return False
        except sqlite3.OperationalError as exc:
            assert "locked" in str(exc)
            return True
        finally:
            probe.close()

    def spy(name, real):
        def call(*args):
            seen.append((name, write_locked()))
            return real(*args)

        monkeypatch.setattr(credentials, name, call)

    spy("hash_password", credentials.hash_password)
    spy("verify_password", credentials.verify_password)
    return seen


def test_creating_a_user_and_changing_a_password_hash_outside_the_write_lock(client, lock_seen_by_argon2):
    r = client.post("/api/users", json={"name": "alice", "role": "engineer", "password": PASSWORD})
    assert r.status_code == 201, r.text
    r = client.patch(f"/api/users/{r.json()['id']}", json={"password": PASSWORD + "!"})
    assert r.status_code == 200, r.text
    assert lock_seen_by_argon2 == [("hash_password", False), ("hash_password", False)]


def test_sign_in_verifies_and_rehashes_outside_the_write_lock(
    client, anon_client, lock_seen_by_argon2, monkeypatch
):
    assert (
        client.post(
            "/api/users", json={"name": "alice", "role": "engineer", "password": PASSWORD}
        ).status_code
        == 201
    )
    lock_seen_by_argon2.clear()
    monkeypatch.setattr(credentials, "needs_rehash", lambda _h: True)  # as after raising the hasher's cost
    r = anon_client.post("/api/auth/login", json={"username": "alice", "password": PASSWORD})
    assert r.status_code == 200, r.text
    assert lock_seen_by_argon2 == [("verify_password", False), ("hash_password", False)]
    r = anon_client.post("/api/auth/login", json={"username": "alice", "password": "wrong password!"})
    assert r.status_code == 401
    assert lock_seen_by_argon2[-1] == ("verify_password", False)
