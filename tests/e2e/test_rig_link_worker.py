"""The real-rig path end to end: `roadlab serve`, `roadlab worker --rig udp://` and `roadlab rig-emulator`, three processes."""

from __future__ import annotations

import signal
import time

import pytest

from tests.e2e.conftest import Lab
from tests.e2e.harness import wait_for
from tests.e2e.rig_link import RT_PRIORITY, start_emulator

TERMINAL = {"completed", "failed", "aborted", "interrupted"}


def test_a_udp_run_completes_with_loop_timing_and_a_killed_worker_nulls_the_rig_and_is_not_retried(
    lab: Lab,
) -> None:
    emu = start_emulator()
    try:
        rig = lab.api.post("/api/rigs", {"name": "bench-e2e", "kind": "udp", "link_address": emu.address})
        ref = lab.reference(rig["id"], 3.0, amp_m=0.005)
        run = lab.run(rig["id"], ref["id"])
        udp = ("--rig", f"udp://{emu.address}", "--rt-priority", RT_PRIORITY)
        worker = lab.worker(rig, *udp, "--max-runs", "1")
        done = lab.api.wait_run(run["id"], TERMINAL, 120)
        assert done["state"] == "completed", (done["terminal_reason"], worker.log()[-3000:])
        assert worker.wait(30) == 0
        report = lab.api.get(f"/api/runs/{run['id']}/report")
        timing, link = report["live_metrics"]["loop_timing"], report["live_metrics"]["link"]
        assert timing["ticks"] == 3001 and timing["period_us"]["p50"] == pytest.approx(1000, abs=50)
        assert link["applied"] > 2900 and link["corrupt"] == 0 and link["rig"] == "roadlab-rig-emulator"
        assert report["actuators"]["front"]["rmse_m"] < 1e-3

        # a worker killed mid-run: the rig nulls its valves within its watchdog, the run is never retried
        run = lab.run(rig["id"], ref["id"])
        worker = lab.worker(rig, *udp, tag="-killed")
        wait_for(lambda: lab.api.run(run["id"])["state"] == "running", 120, "the udp run to start")
        wait_for(lambda: not emu.stats()["valves_null"], 10, "the rig to follow the worker's commands")
        time.sleep(0.5)
        before = emu.stats()["watchdog_nulls"]
        worker.signal(signal.SIGKILL)
        killed = time.monotonic()
        stats = wait_for(
            lambda: (s := emu.stats())["watchdog_nulls"] > before and s, 2, "the rig's watchdog null"
        )
        assert stats["valves_null"] and stats["null_events"][-1]["t_null_monotonic"] - killed < 0.025
        done = lab.api.wait_run(run["id"], TERMINAL, lab.server.lease_seconds + 10)
        assert (
            done["state"] == "interrupted" and done["retried_by_id"] is None
        )  # a physical rig: never automatically
        time.sleep(1.0)  # past the retry backoff a sim run would have been retried by now
        runs = lab.api.get("/api/runs", params={"rig_id": rig["id"], "limit": 50})["items"]
        assert sorted(r["state"] for r in runs) == ["completed", "interrupted"]
    finally:
        emu.kill()
