"""Every OpenAPI route against anonymous, viewer, engineer, operator, admin and worker callers.

A caller the route refuses gets 401 (no credentials) or 403 (role, or a worker token outside the
worker protocol); a caller it admits gets anything else (a 2xx, or a 404/409/422 about the request,
which carries no body here). GET routes not listed below must be readable by every signed-in
person; any other new route must be added to EXPECTED, with the least role it needs."""

from __future__ import annotations

from typing import Any

import pytest

from tests.api_fuzz_seed import Seeds, seed
from tests.auth_support import role_headers, worker_headers

PUBLIC, VIEWER, ENGINEER, OPERATOR, ADMIN, WORKER = (
    "public",
    "viewer",
    "engineer",
    "operator",
    "admin",
    "worker",
)
CALLERS = ("anonymous", "viewer", "worker", "engineer", "operator", "admin")  # deletes come last

EXPECTED: dict[tuple[str, str], str] = {
    ("GET", "/api/health"): PUBLIC,
    ("POST", "/api/auth/login"): PUBLIC,
    ("POST", "/api/auth/logout"): VIEWER,
    ("GET", "/api/audit"): ADMIN,
    ("GET", "/api/users"): ADMIN,
    ("POST", "/api/users"): ADMIN,
    ("PATCH", "/api/users/{user_id}"): ADMIN,
    ("GET", "/api/tokens"): ADMIN,
    ("POST", "/api/tokens"): ADMIN,
    ("POST", "/api/tokens/{token_id}/revoke"): ADMIN,
    ("POST", "/api/recordings"): ENGINEER,
    ("PATCH", "/api/recordings/{recording_id}"): ENGINEER,
    ("DELETE", "/api/recordings/{recording_id}"): ENGINEER,
    ("PATCH", "/api/recordings/{recording_id}/channels/{channel_name}"): ENGINEER,
    ("POST", "/api/recordings/{recording_id}/fits"): ENGINEER,
    ("DELETE", "/api/fits/{fit_id}"): ENGINEER,
    ("POST", "/api/references"): ENGINEER,
    ("POST", "/api/references/upload"): ENGINEER,
    ("POST", "/api/references/preview"): ENGINEER,  # computes as a job: not for viewers
    ("POST", "/api/recordings/{recording_id}/resample"): ENGINEER,
    ("DELETE", "/api/references/{reference_id}"): ENGINEER,
    ("POST", "/api/rigs"): ADMIN,
    ("PATCH", "/api/rigs/{rig_id}"): OPERATOR,  # tighten limits; loosening and the rest: admin
    ("POST", "/api/runs"): ENGINEER,  # on a physical rig: operator (test_attacks)
    ("POST", "/api/runs/{run_id}/abort"): VIEWER,  # stopping is always allowed
    ("POST", "/api/campaigns"): ENGINEER,
    ("POST", "/api/campaigns/{campaign_id}/pause"): VIEWER,
    ("POST", "/api/campaigns/{campaign_id}/resume"): ENGINEER,
    ("POST", "/api/campaigns/{campaign_id}/cancel"): VIEWER,
    ("POST", "/api/workers/register"): WORKER,
    ("POST", "/api/workers/{worker_id}/claim"): WORKER,
    ("POST", "/api/runs/{run_id}/start"): WORKER,
    ("POST", "/api/runs/{run_id}/release"): WORKER,
    ("POST", "/api/runs/{run_id}/heartbeat"): WORKER,
    ("POST", "/api/runs/{run_id}/result"): WORKER,
    ("POST", "/api/recordings/{recording_id}/damage"): ENGINEER,
    ("POST", "/api/references/{reference_id}/damage"): ENGINEER,
    ("POST", "/api/runs/{run_id}/damage"): ENGINEER,
    ("POST", "/api/campaigns/plan"): ENGINEER,
    ("PUT", "/api/campaigns/{campaign_id}/damage-target"): ENGINEER,
    ("POST", "/api/jobs/{job_id}/cancel"): ENGINEER,
    ("POST", "/api/iterations"): ENGINEER,  # on a physical rig: operator (as runs)
    ("POST", "/api/iterations/{iteration_id}/abort"): VIEWER,  # stopping is always allowed
}
RANK = {VIEWER: 1, ENGINEER: 2, OPERATOR: 3, ADMIN: 4}


def _routes(client: Any) -> list[tuple[str, str]]:
    spec = client.get("/openapi.json").json()
    return [
        (m.upper(), p)
        for p, ops in spec["paths"].items()
        for m in ops
        if m in ("get", "post", "put", "patch", "delete")
    ]


def _needed(method: str, path: str) -> str | None:
    return EXPECTED.get((method, path), VIEWER if method == "GET" else None)


def _admitted(needed: str, method: str, caller: str) -> bool:
    if needed == PUBLIC:
        return True
    if caller == "anonymous":
        return False
    if needed == WORKER:
        return caller == "worker"
    if caller == "worker":
        return needed == VIEWER and method == "GET"  # a worker reads (its reference, stored runs)
    return RANK[caller] >= RANK[needed]


def _path(template: str, seeds: Seeds, spare_token_id: int) -> str:
    values = {
        "user_id": "1",
        "token_id": str(spare_token_id),  # revoking it harms no caller of the matrix
        "job_id": "1",
        "channel_name": seeds.channel_names[0],
        "run_id": str(seeds.leased_run_id),
    }
    for name in (
        "recording_id",
        "fit_id",
        "reference_id",
        "rig_id",
        "worker_id",
        "campaign_id",
        "iteration_id",
    ):
        values[name] = str(seeds.ids_for(name)[0])
    return template.format_map(values)


def test_every_route_is_in_the_matrix(client) -> None:
    unknown = [f"{m} {p}" for m, p in _routes(client) if _needed(m, p) is None]
    assert not unknown, f"add these routes to EXPECTED with the least role they need: {unknown}"
    stale = [f"{m} {p}" for m, p in EXPECTED if (m, p) not in set(_routes(client))]
    assert not stale, f"EXPECTED lists routes that no longer exist: {stale}"


# who may call what is decided above the database: one backend is enough (the API suites run on both)
@pytest.mark.parametrize("migrated_database_url", ["sqlite"], indirect=True)
def test_role_matrix(client, anon_client) -> None:
    seeds = seed(client, 0)
    spare = client.post("/api/tokens", json={"user": "admin", "role": "viewer", "name": "spare"}).json()["id"]
    headers = {
        "anonymous": {},
        "worker": worker_headers(seeds.rig_name),  # bound to the seeded runs' rig
        **{role: role_headers(role) for role in ("viewer", "engineer", "operator", "admin")},
    }
    wrong: list[str] = []
    routes = _routes(client)
    assert len(routes) >= 50, routes
    for caller in CALLERS:
        for method, template in routes:
            needed = _needed(method, template)
            assert needed is not None
            path = _path(template, seeds, spare)
            r = anon_client.request(method, path, headers=headers[caller])
            admitted = _admitted(needed, method, caller)
            refused_with = 401 if caller == "anonymous" else 403
            if admitted and r.status_code in (401, 403):
                wrong.append(f"{caller} {method} {template}: refused {r.status_code} {r.text[:120]}")
            elif not admitted and r.status_code != refused_with:
                wrong.append(f"{caller} {method} {template}: expected {refused_with}, got {r.status_code}")
            assert r.status_code < 500, f"{caller} {method} {path}: {r.status_code} {r.text[:300]}"
    assert not wrong, "\n".join(wrong)


@pytest.mark.parametrize("scheme", ["Basic dXNlcjpwYXNz", "Bearer", "Bearer rl_not-a-token", "Bearer x" * 50])
def test_bad_credentials_are_401(anon_client, scheme: str) -> None:
    r = anon_client.get("/api/runs", headers={"Authorization": scheme})
    assert r.status_code == 401, r.text
    assert r.headers["www-authenticate"] == "Bearer"
