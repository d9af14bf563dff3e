"""The typed claim against what the server really sends (its ClaimResponse through the API)."""

from __future__ import annotations

import copy

import pytest

from roadlab_core.errors import InvalidInput
from roadlab_core.wire.claim import Claim
from tests.auth_support import worker_headers
from tests.rig_worker.worker.test_worker_loop import _setup, _worker


def _claim_json(client, rig_name: str, **rig_fields) -> tuple[dict, dict]:
    rig, ref = _setup(client, rig_name, **rig_fields)
    client.post(
        "/api/runs",
        json={
            "reference_id": ref["id"],
            "rig_id": rig["id"],
            "controller": {"kind": "pid", "gains": {"kp": 3.0}},
            "limits": {"following_error_m": 0.02},
        },
    )
    headers = worker_headers(rig_name)
    worker = client.post(
        "/api/workers/register",
        json={"rig_name": rig_name, "rig_kind": "sim", "hostname": "h", "pid": 1},
        headers=headers,
    ).json()
    resp = client.post(f"/api/workers/{worker['worker_id']}/claim", headers=headers)
    assert resp.status_code == 200, resp.text
    return rig, resp.json()


def test_a_real_claim_parses_field_for_field(sqlite_client) -> None:
    rig, raw = _claim_json(sqlite_client, "claim-1", imperfections={"seed": 7})
    claim = Claim.from_json(raw)
    assert claim.run_id == raw["run"]["id"] and claim.lease_token == raw["lease_token"]
    assert claim.reference_samples_url == raw["reference_samples_url"]
    assert (claim.controller.kind, claim.controller.gains) == ("pid", {"kp": 3.0})
    assert claim.limits["following_error_m"] == 0.02  # the run's override ...
    assert claim.limits["pressure_max_pa"] == rig["limits"]["pressure_max_pa"]  # ... on the rig's limits
    assert claim.geometry == rig["geometry"]
    assert claim.imperfections == {"seed": 7}
    assert claim.run == raw["run"] and claim.lease_expires_at == raw["lease_expires_at"]


@pytest.mark.parametrize(
    ("path", "value", "named"),
    [
        (("run", "id"), "12", "claim.run.id must be an integer"),
        (("lease_token",), None, "claim.lease_token must be a non-empty string"),
        (("controller", "kind"), 3, "claim.controller.kind"),
        (("controller", "gains", "kp"), float("nan"), "claim.controller.gains.kp must be a finite number"),
        (("limits", "following_error_m"), "x", "claim.limits.following_error_m"),
        (("geometry",), [], "claim.geometry must be a JSON object"),
        (("imperfections", "seed"), [1], "claim.imperfections.seed"),
    ],
)
def test_a_bad_field_is_named(sqlite_client, path, value, named) -> None:
    _, raw = _claim_json(sqlite_client, "claim-bad")
    bad = copy.deepcopy(raw)
    node = bad
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    with pytest.raises(InvalidInput, match=named.replace(".", r"\.")):
        Claim.from_json(bad)
    assert issubclass(InvalidInput, ValueError)
    # whose lease it is still parses unless that is what broke: the worker can fail the run with the reason
    assert (Claim.lease_of(bad) is None) == (path[0] in ("run", "lease_token"))


def test_the_worker_fails_a_claim_it_cannot_read_with_the_reason(sqlite_client) -> None:
    client = sqlite_client
    _, raw = _claim_json(client, "claim-worker")
    raw["controller"]["gains"] = {"kp": "fast"}
    worker = _worker(client, "claim-worker")
    worker._register()
    outcome = worker.execute(raw)
    assert (outcome.status, outcome.uploaded) == ("failed", True)
    run = client.get(f"/api/runs/{raw['run']['id']}").json()
    assert run["state"] == "failed" and run["timestamps"]["started_at"] is None
    assert (
        "worker could not read the claim: claim.controller.gains.kp must be a finite number"
        in (run["terminal_reason"])
    )
