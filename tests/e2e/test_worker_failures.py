"""Workers that die, freeze, or lose their server mid-run: leases keep every run accounted for."""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.e2e.conftest import Lab, _lab
from tests.e2e.harness import wait_for

pytestmark = pytest.mark.slow

TERMINAL = {"completed", "failed", "aborted", "interrupted"}


def _under_way(lab: Lab, run_id: int, fraction: float) -> dict:
    return wait_for(
        lambda: (
            (r := lab.api.run(run_id))["state"] == "running"
            and (r["progress"] or {}).get("fraction", 0) > fraction
            and r
        ),
        60,
        f"run {run_id} past {fraction:.0%}",
    )


def test_kill_9_mid_run_interrupts_within_the_lease_and_pauses_the_campaign(lab_no_retry: Lab) -> None:
    lab = lab_no_retry
    rig = lab.rig()
    ref = lab.reference(rig["id"], 8.0)
    campaign = lab.api.post(
        "/api/campaigns",
        {"name": "kill -9", "rig_id": rig["id"], "blocks": [{"reference_id": ref["id"], "repetitions": 2}]},
    )
    worker = lab.worker(rig, "--real-time")
    run = wait_for(
        lambda: lab.api.get(f"/api/campaigns/{campaign['id']}")["progress"]["current_run_id"], 60, "a run"
    )
    _under_way(lab, run, 0.1)
    worker.proc.kill()  # SIGKILL: no fade, no upload, no goodbye
    killed_at = time.monotonic()
    done = lab.api.wait_run(run, TERMINAL, lab.server.lease_seconds + 5)
    assert time.monotonic() - killed_at <= lab.server.lease_seconds + 2.0
    assert done["state"] == "interrupted"
    assert "lease expired" in done["terminal_reason"]
    assert not done["has_result"]
    c = wait_for(
        lambda: (c := lab.api.get(f"/api/campaigns/{campaign['id']}"))["state"] == "paused" and c, 10, "pause"
    )
    assert c["pause_reason"]
    assert c["progress"]["runs_completed"] == 0
    queued = lab.api.get("/api/runs", params={"campaign_id": campaign["id"], "state": "queued"})["items"]
    assert len(queued) <= 1  # the second repetition waits; nothing raced on


def test_sigstop_past_the_lease_then_sigcont_late_upload_rejected(lab_no_retry: Lab) -> None:
    lab = lab_no_retry
    rig = lab.rig()
    ref = lab.reference(rig["id"], 5.0)
    run = lab.run(rig["id"], ref["id"])
    worker = lab.worker(rig, "--real-time", "--max-runs", "1")
    _under_way(lab, run["id"], 0.2)
    worker.signal(signal.SIGSTOP)
    try:
        done = lab.api.wait_run(run["id"], TERMINAL, lab.server.lease_seconds + 5)
        assert done["state"] == "interrupted"
        time.sleep(0.5)
    finally:
        worker.signal(signal.SIGCONT)
    assert worker.wait(30) == 0
    log = worker.log()
    assert "lease" in log and ("nothing will be uploaded" in log or "upload rejected" in log), log[-2000:]
    after = lab.api.run(run["id"])
    assert after["state"] == "interrupted" and not after["has_result"]  # the late worker wrote nothing


@pytest.fixture(scope="module")
def lab_long_lease(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Lab]:
    """Leases long enough to outlive a server restart (15 s, the default: a cold start takes ~5 s here)."""
    yield from _lab(Path(tmp_path_factory.mktemp("e2e-restart")), lease_seconds=15.0)


def test_server_restart_mid_run_the_run_still_completes(lab_long_lease: Lab) -> None:
    lab = lab_long_lease
    rig = lab.rig()
    ref = lab.reference(rig["id"], 7.0)
    run = lab.run(rig["id"], ref["id"])
    worker = lab.worker(rig, "--real-time", "--max-runs", "1")
    _under_way(lab, run["id"], 0.15)
    lab.server.stop(signal.SIGKILL)  # a crash, not a polite shutdown
    time.sleep(1.0)
    lab.server.start()
    done = lab.api.wait_run(run["id"], TERMINAL, 30)
    assert done["state"] == "completed", done["terminal_reason"]
    assert done["attempt"] == 1 and done["has_result"]
    assert worker.wait(20) == 0
    report = lab.api.get(f"/api/runs/{run['id']}/report")
    assert report["duration_s"] == pytest.approx(7.0, abs=0.01)  # the whole run, not a truncated one
    assert "retrying" in worker.log()
