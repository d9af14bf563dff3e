"""Test helpers of access control: users and tokens written straight into the test database.

Users made here have no password (no argon2 work per test); they act through bearer tokens. One user
per role, named after it ("admin", "operator", ...), created on first use."""

from __future__ import annotations

from typing import Any

ROLES = ("viewer", "engineer", "operator", "admin")
_cache: dict[tuple[str, str, str | None], str] = {}


def mint_token(role: str = "admin", rig: str | None = None, user: str | None = None) -> str:
    """A bearer token of `role` (or, with `rig`, a worker token for that rig owned by "admin")."""
    from server.auth import repository, service
    from server.auth.schemas import UserCreate
    from server.config import get_settings
    from server.db import new_session

    owner = user or ("admin" if rig is not None else role)
    key = (get_settings().resolved_database_url, owner if rig is None else f"{owner}@{role}", rig)
    if key in _cache:
        return _cache[key]
    session = new_session()
    try:
        if repository.user_by_name(session, owner) is None:
            owner_role = role if role in ROLES else "admin"
            service.create_user(session, UserCreate(name=owner, role=owner_role), by="tests")  # type: ignore[arg-type]
        _, secret = service.create_token(
            session, user_name=owner, role=None if rig else role, rig=rig, name="tests"
        )
        session.commit()
    finally:
        session.close()
    _cache[key] = secret
    return secret


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def role_headers(role: str) -> dict[str, str]:
    return bearer(mint_token(role))


def worker_headers(rig: str) -> dict[str, str]:
    """Headers of a worker token bound to the rig named `rig`."""
    return bearer(mint_token("worker", rig=rig))


def signed_in_client(app: Any, role: str = "admin", **kwargs: Any) -> Any:
    """A TestClient on `app` acting as `role` (enter it with `with` to run the app's lifespan)."""
    from fastapi.testclient import TestClient

    return TestClient(app, headers=role_headers(role), **kwargs)


def rig_name_of_run(client: Any, run_id: int) -> str:
    run = client.get(f"/api/runs/{run_id}").json()
    return str(client.get(f"/api/rigs/{run['rig_id']}").json()["name"])


def worker_headers_for_run(client: Any, run_id: int) -> dict[str, str]:
    """The worker token of the rig a run is on (for start/heartbeat/result in tests)."""
    return worker_headers(rig_name_of_run(client, run_id))
