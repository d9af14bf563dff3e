"""A server restarted while a fit job runs: the job is re-run from the start by the next server
(attempts 2, one fit stored), its computing process does not outlive the killed server, and a job
whose server keeps stopping is failed with the reason after MAX_ATTEMPTS; never a half-written
record. Real `roadlab serve` processes on one SQLite file (docs/jobs.md)."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from server.jobs.runner import MAX_ATTEMPTS
from tests.e2e.harness import Api, ServerProcess, wait_for
from tests.server.fits.recording_helpers import recording_csv

pytestmark = pytest.mark.slow

LEASE_S = 2.0
QUICK_FIT = {"channel": "az_front", "k": 120}  # a few seconds of CPU: killed while it runs, then re-run
ENDLESS_FIT = {"channel": "az_front", "k": 900}  # minutes of CPU: never ends within the test


@pytest.fixture
def server(tmp_path: Path) -> Iterator[ServerProcess]:
    proc = ServerProcess(
        tmp_path, env_extra={"ROADLAB_JOB_LEASE_S": str(LEASE_S), "ROADLAB_JOB_WORKERS": "2"}
    )
    proc.start(timeout_s=180)  # a loaded machine: the first start imports the numerics
    try:
        yield proc
    finally:
        proc.stop(signal.SIGKILL)


def _descendants(pid: int) -> set[int]:
    """PIDs below `pid` (children, the forkserver, the job processes it forked)."""
    parents: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            parents[int(entry)] = int(stat.rsplit(")", 1)[1].split()[1])
    found: set[int] = set()
    frontier = {pid}
    while frontier:
        frontier = {p for p, pp in parents.items() if pp in frontier} - found
        found |= frontier
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _recording(api: Api) -> int:
    files = {"file": ("restart.csv", recording_csv(seed=3), "text/csv")}
    return int(api.post("/api/recordings", files=files, data={"name": "restart"})["id"])


def _running_job(api: Api, recording_id: int, body: dict[str, Any]) -> dict[str, Any]:
    r = api.http.post(f"/api/recordings/{recording_id}/fits?async=true", json=body)
    assert r.status_code == 202, r.text
    url = r.json()["url"]
    # running, and its process computing (it reported progress; the first job waits for the forkserver)
    return wait_for(  # type: ignore[no-any-return]
        lambda: (j := api.get(url))["state"] == "running" and j["message"].startswith("fitting") and j,
        120,
        f"{url} to compute",
    )


def _wait_state(api: Api, url: str, states: set[str], timeout_s: float) -> dict[str, Any]:
    return wait_for(  # type: ignore[no-any-return]
        lambda: (j := api.get(url))["state"] in states and j, timeout_s, f"{url} in {sorted(states)}"
    )


def test_fit_jobs_running_when_the_server_stops_are_rerun_or_failed_with_the_reason(
    server: ServerProcess,
) -> None:
    """Two fits run when the server is killed (SIGKILL: no shutdown code runs). The next server
    re-runs both from the start: the quick one succeeds (attempt 2, exactly one fit). The endless
    one is stopped twice more by graceful stops (SIGTERM, e.g. an upgrade) and then failed with the
    reason, nothing stored."""
    api = server.api()
    rec = _recording(api)
    quick = _running_job(api, rec, QUICK_FIT)
    endless = _running_job(api, rec, ENDLESS_FIT)
    assert quick["attempts"] == endless["attempts"] == 1
    assert server.proc is not None
    below = _descendants(server.proc.pid)
    assert below, "the jobs run in child processes of the server"
    server.stop(signal.SIGKILL)
    api.close()
    # the jobs' processes do not compute on without their server
    wait_for(lambda: not any(_alive(p) for p in below), 30, "the jobs' processes to end with their server")

    server.start(timeout_s=180)
    api = server.api()
    try:
        done = _wait_state(api, quick["url"], {"succeeded", "failed", "cancelled"}, 180)
        assert done["state"] == "succeeded", done
        assert done["attempts"] == 2 and done["error"] is None
        fit = api.get(done["result"]["url"])
        assert fit["k"] == QUICK_FIT["k"] and 0.99 < fit["r2"] <= 1.0
        # the same fit as an uninterrupted one: the re-run started from the start
        again = api.post(f"/api/recordings/{rec}/fits", json=QUICK_FIT)
        assert again["r2"] == pytest.approx(fit["r2"], rel=1e-9)
        assert again["cos"] == pytest.approx(fit["cos"], rel=1e-9, abs=1e-12)
        fits = api.get(f"/api/recordings/{rec}/fits")["items"]
        assert sorted(f["id"] for f in fits) == sorted([fit["id"], again["id"]])  # none half-written

        for attempt in range(2, MAX_ATTEMPTS + 1):
            job = wait_for(
                lambda a=attempt, api=api: (
                    (j := api.get(endless["url"]))["message"].startswith("fitting")
                    and j["attempts"] == a
                    and j
                ),
                180,
                f"attempt {attempt} of the endless fit to compute",
            )
            assert job["state"] == "running"
            server.stop(signal.SIGTERM)
            api.close()
            server.start(timeout_s=180)
            api = server.api()
        failed = _wait_state(api, endless["url"], {"succeeded", "failed", "cancelled"}, 60)
        assert failed["state"] == "failed" and failed["attempts"] == MAX_ATTEMPTS
        assert failed["error"]["status_code"] == 500
        assert f"the server stopped while the job ran, {MAX_ATTEMPTS} times" in failed["error"]["detail"]
        assert len(api.get(f"/api/recordings/{rec}/fits")["items"]) == 2
        assert api.get("/api/health")["status"] == "ok"
    finally:
        api.close()
