"""A stop (SIGTERM) between claim and start: the worker releases the run back to the queue instead of
ending it `aborted`, and another worker then runs it as the same attempt."""

from __future__ import annotations

from typing import Any

import pytest

from rig_worker.client import ApiError
from rig_worker.worker import Worker
from tests.rig_worker.worker.test_worker_loop import _setup, _worker


def _stop_on(worker: Worker, event: str) -> list[str]:
    """Request a stop (as the SIGTERM handler does) when the worker reports `event`; the events seen."""
    seen: list[str] = []

    def on_event(kind: str, _data: dict[str, Any]) -> None:
        seen.append(kind)
        if kind == event:
            worker.request_stop("signal SIGTERM")

    worker.on_event = on_event
    return seen


@pytest.mark.parametrize("stop_at", ["claimed", "preflight"])  # before and after the reference download
def test_sigterm_before_start_releases_the_run(client, stop_at: str) -> None:
    rig, ref = _setup(client, f"release-{stop_at}")
    run = client.post("/api/runs", json={"reference_id": ref["id"], "rig_id": rig["id"]}).json()
    worker = _worker(client, rig["name"])
    seen = _stop_on(worker, stop_at)
    assert worker.run() == 0
    (outcome,) = worker.outcomes
    assert outcome.status == "released" and not outcome.uploaded and "SIGTERM" in outcome.reason
    assert "released" in seen and "started" not in seen
    back = client.get(f"/api/runs/{run['id']}").json()
    assert back["state"] == "queued" and back["attempt"] == 1 and back["has_result"] is False
    assert client.get("/api/runs").json()["total"] == 1  # no retry row

    nxt = _worker(client, rig["name"], max_runs=1)
    assert nxt.run() == 0
    assert [(o.run_id, o.status) for o in nxt.outcomes] == [(run["id"], "completed")]
    done = client.get(f"/api/runs/{run['id']}").json()
    assert done["state"] == "completed" and done["attempt"] == 1


def test_a_server_without_release_gets_the_run_ended_aborted(client, monkeypatch) -> None:
    """Fallback for an older server (404 on the release call): the run ends `aborted` with the reason."""
    rig, ref = _setup(client, "release-old-server")
    run = client.post("/api/runs", json={"reference_id": ref["id"], "rig_id": rig["id"]}).json()
    worker = _worker(client, rig["name"])
    _stop_on(worker, "claimed")

    def no_release(*_args: Any, **_kwargs: Any) -> dict[str, Any]:
        raise ApiError(404, "Not Found", "release")

    monkeypatch.setattr(worker.client, "release", no_release)
    assert worker.run() == 0
    (outcome,) = worker.outcomes
    assert outcome.status == "aborted" and outcome.uploaded
    done = client.get(f"/api/runs/{run['id']}").json()
    assert done["state"] == "aborted" and "before the run started" in done["terminal_reason"]
    assert done["timestamps"]["started_at"] is None


def test_a_completed_result_the_server_refuses_is_kept_as_failed(client, monkeypatch) -> None:
    """The server refuses `completed` for a recording with non-finite feedback (422); the worker then
    uploads the same recording as `failed` with the server's reason instead of losing it."""
    from dataclasses import replace

    import numpy as np

    from rig_worker.backends.sim import SimRigSession

    rig, ref = _setup(client, "refused-completed")
    run = client.post("/api/runs", json={"reference_id": ref["id"], "rig_id": rig["id"]}).json()
    recorded = SimRigSession.recording

    def with_a_dropout(self: SimRigSession) -> Any:  # a reading lost on the way, the loop never saw it
        rec = recorded(self)
        x = rec.x_m.copy()
        x[rec.n // 2, 1] = np.nan
        return replace(rec, x_m=x)

    monkeypatch.setattr(SimRigSession, "recording", with_a_dropout)
    worker = _worker(client, rig["name"], max_runs=1)
    assert worker.run() == 0
    (outcome,) = worker.outcomes
    assert outcome.status == "failed" and outcome.uploaded
    done = client.get(f"/api/runs/{run['id']}").json()
    assert done["state"] == "failed"
    assert done["terminal_reason"].startswith("the server refused the result as completed: recording: ")
    assert "x_m at tick" in done["terminal_reason"]
    report = client.get(f"/api/runs/{run['id']}/report").json()
    assert report["n_samples"] > 1000 and report["n_valid_samples"] == report["n_samples"] // 2
