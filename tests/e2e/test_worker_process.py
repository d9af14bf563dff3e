"""Real `roadlab worker` processes against a real `roadlab serve` process: campaigns, a worker pool,
abort, SIGTERM, a safety trip and a pre-flight refusal as they appear over the REST API."""

from __future__ import annotations

import re
import signal

import pytest

from tests.e2e.conftest import Lab
from tests.e2e.harness import wait_for

pytestmark = pytest.mark.slow

TERMINAL = {"completed", "failed", "aborted", "interrupted"}


def _runs(lab: Lab, **params: object) -> list[dict]:
    return lab.api.get("/api/runs", params={"limit": 500, **params})["items"]


def test_campaign_of_several_blocks_completes_in_order(lab: Lab) -> None:
    rig = lab.rig()
    ref_a = lab.reference(rig["id"], 1.5)
    ref_b = lab.reference(rig["id"], 1.0, amp_m=0.005, f_hz=3.0)
    blocks = [(ref_a, 2), (ref_b, 3), (ref_a, 1)]
    campaign = lab.api.post(
        "/api/campaigns",
        {
            "name": "e2e blocks",
            "rig_id": rig["id"],
            "blocks": [{"reference_id": r["id"], "repetitions": n} for r, n in blocks],
        },
    )
    worker = lab.worker(rig)
    done = wait_for(
        lambda: (c := lab.api.get(f"/api/campaigns/{campaign['id']}"))["state"] == "completed" and c,
        90,
        "the campaign to complete",
    )
    assert done["progress"]["runs_completed"] == 6 and done["progress"]["runs_unsuccessful"] == 0
    runs = _runs(lab, campaign_id=campaign["id"])
    assert len(runs) == 6 and all(r["state"] == "completed" for r in runs)
    position = {b["id"]: b["position"] for b in done["blocks"]}
    executed = sorted(runs, key=lambda r: r["timestamps"]["started_at"])
    order = [(position[r["block_id"]], r["repetition"]) for r in executed]
    assert order == [(0, 1), (0, 2), (1, 1), (1, 2), (1, 3), (2, 1)]
    assert [r["reference_id"] for r in executed] == [ref_a["id"]] * 2 + [ref_b["id"]] * 3 + [ref_a["id"]]
    for block in done["blocks"]:
        assert block["completed"] == block["repetitions"]
    worker.signal(signal.SIGTERM)
    assert worker.wait(20) == 0


def test_two_workers_twenty_runs_each_executed_exactly_once(lab: Lab) -> None:
    rig = lab.rig()
    ref = lab.reference(rig["id"], 0.6, amp_m=0.004)
    ids = [lab.run(rig["id"], ref["id"])["id"] for _ in range(20)]
    workers = [lab.worker(rig, "--real-time", tag=f"-{i}") for i in range(2)]
    for run_id in ids:
        lab.api.wait_run(run_id, TERMINAL, 120)
    runs = {r["id"]: r for r in _runs(lab, rig_id=rig["id"])}
    assert set(runs) == set(ids)  # no retries, no extra attempts
    assert all(
        runs[i]["state"] == "completed" and runs[i]["attempt"] == 1 and runs[i]["has_result"] for i in ids
    )
    for w in workers:
        w.signal(signal.SIGTERM)
        assert w.wait(20) == 0
    claims: list[int] = []
    per_worker = []
    for w in workers:
        mine = [int(m) for m in re.findall(r"claimed run (\d+)", w.log())]
        per_worker.append(mine)
        claims += mine
    assert sorted(claims) == sorted(ids)  # each run claimed (and executed) by exactly one worker, once
    assert all(per_worker), f"both workers should have served runs: {[len(p) for p in per_worker]}"
    executors = {runs[i]["traceability"]["worker_id"] for i in ids}
    assert len(executors) == 2


def test_abort_mid_run_fades_out_and_ends_aborted(lab: Lab) -> None:
    rig = lab.rig()
    ref = lab.reference(rig["id"], 6.0)
    run = lab.run(rig["id"], ref["id"])
    lab.worker(rig, "--real-time")
    wait_for(
        lambda: (
            (r := lab.api.run(run["id"]))["state"] == "running"
            and (r["progress"] or {}).get("fraction", 0) > 0.15
        ),
        60,
        "the run to be well under way",
    )
    lab.api.post(f"/api/runs/{run['id']}/abort")
    done = lab.api.wait_run(run["id"], TERMINAL, 15)
    assert done["state"] == "aborted"
    assert "operator abort: faded out" in done["terminal_reason"]
    report = lab.api.get(f"/api/runs/{run['id']}/report")
    events = report["safety_events"]
    assert [e["name"] for e in events] == ["operator_abort"]
    t_abort = events[0]["t_s"]
    assert 0.9 < t_abort < 5.5
    # the recording stops when the fade (0.5 s by default) has reached the hold position
    assert report["duration_s"] == pytest.approx(t_abort + 0.5, abs=0.005)


def test_sigterm_fades_out_uploads_aborted_and_exits_zero(lab: Lab) -> None:
    rig = lab.rig()
    ref = lab.reference(rig["id"], 6.0)
    run = lab.run(rig["id"], ref["id"])
    worker = lab.worker(rig, "--real-time")
    wait_for(
        lambda: (
            (r := lab.api.run(run["id"]))["state"] == "running"
            and (r["progress"] or {}).get("fraction", 0) > 0.1
        ),
        60,
        "the run to be under way",
    )
    worker.signal(signal.SIGTERM)
    assert worker.wait(20) == 0
    done = lab.api.run(run["id"])
    assert done["state"] == "aborted"
    assert "worker stopped (SIGTERM)" in done["terminal_reason"]
    events = lab.api.get(f"/api/runs/{run['id']}/report")["safety_events"]
    assert [e["name"] for e in events] == ["stop_signal"]


def test_safety_trip_is_recorded_in_the_run_report(lab: Lab) -> None:
    rig = lab.rig(imperfections={"fault": "position_stuck", "fault_actuator": "rear", "fault_t_s": 0.8})
    ref = lab.reference(rig["id"], 2.0)
    run = lab.run(rig["id"], ref["id"])
    lab.worker(rig, "--max-runs", "1")
    done = lab.api.wait_run(run["id"], TERMINAL, 60)
    assert done["state"] == "failed"
    assert done["terminal_reason"].startswith("safety trip: rear actuator position feedback stuck")
    (event,) = lab.api.get(f"/api/runs/{run['id']}/report")["safety_events"]
    assert event["name"] == "feedback_stuck" and event["actuator"] == 1 and event["t_s"] > 0.8


def test_preflight_refusal_fails_the_run_and_the_rig_never_moves(lab: Lab) -> None:
    # a position transducer that reads NaN from the start: pre-flight reads the sensors before enabling
    rig = lab.rig(imperfections={"fault": "position_nan", "fault_actuator": "front", "fault_t_s": 0.0})
    ref = lab.reference(rig["id"], 2.0)
    run = lab.run(rig["id"], ref["id"])
    lab.worker(rig, "--max-runs", "1")
    done = lab.api.wait_run(run["id"], TERMINAL, 60)
    assert done["state"] == "failed"
    assert done["terminal_reason"].startswith(
        "pre-flight refused: initial_position: position feedback not finite"
    )
    assert done["timestamps"]["started_at"] is None  # never started: the rig never moved
    report = lab.api.get(f"/api/runs/{run['id']}/report")
    assert report["safety_events"] == []
