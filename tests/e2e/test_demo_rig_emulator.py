"""`roadlab demo --with-rig-emulator` (what `./scripts/start --with-rig-emulator` runs): the demo's second,
physical-path rig works end to end, and every process of the demo ends with it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx

from tests.e2e.harness import REPO, Api, exit_with_this_process, free_port, reference_csv, wait_for
from tests.e2e.rig_link import free_udp_port

TERMINAL = {"completed", "failed", "aborted", "interrupted"}


def _descendants(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-eo", "pid=,ppid="], capture_output=True, text=True, check=True).stdout
    children: dict[int, list[int]] = {}
    for line in out.splitlines():
        p, pp = (int(x) for x in line.split())
        children.setdefault(pp, []).append(p)
    found, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            found.append(c)
            todo.append(c)
    return found


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_the_demo_runs_a_udp_run_on_its_emulated_rig_and_leaves_nothing_behind(tmp_path: Path) -> None:
    port, viser, link = free_port(), free_port(), f"127.0.0.1:{free_udp_port()}"
    env = {**os.environ, **exit_with_this_process(), "ROADLAB_DATA_DIR": str(tmp_path),
           "ROADLAB_DATABASE_URL": f"sqlite:///{tmp_path / 'demo.sqlite3'}", "PYTHONUNBUFFERED": "1"}  # fmt: skip
    argv = [sys.executable, "-m", "roadlab_core.cli", "demo", "--port", str(port), "--viser-port", str(viser)]
    argv += ["--with-rig-emulator", "--rig-emulator-bind", link]
    log = open(tmp_path / "demo.log", "wb")  # noqa: SIM115 (owned by the process)
    demo = subprocess.Popen(argv, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT)
    processes: list[int] = []
    # the demo makes its admin on start; an API token for it, as a lab's script would get one
    wait_for(lambda: (tmp_path / "demo-admin-password.txt").is_file(), 120, "the demo's admin")
    token = subprocess.run(
        [sys.executable, "-m", "roadlab_core.cli", "token", "create", "--user", "demo-admin", "--name", "e2e"],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=120, check=True,
    ).stdout.strip().splitlines()[-1]  # fmt: skip
    api = Api(f"http://127.0.0.1:{port}", token=token)
    api.http.timeout = httpx.Timeout(60.0)  # a demo busy with its own pipeline

    def tail() -> str:
        return (tmp_path / "demo.log").read_text(errors="replace")[-4000:]

    try:

        def rig() -> dict | None:
            try:
                items = api.get("/api/rigs", params={"kind": "udp"})["items"]
            except httpx.HTTPError:
                return None
            found = [api.get(f"/api/rigs/{r['id']}") for r in items if r["name"] == "bench-emulated"]
            return found[0] if found and found[0]["utilisation"]["workers_seen_recently"] else None

        bench = wait_for(rig, 240, "the demo's udp rig and its worker")
        assert bench["link_address"] == link
        resp = api.http.post(
            "/api/references/upload",
            files={"file": ("ref.csv", reference_csv(3.0, amp_m=0.005), "text/csv")},
            data={"rig_id": str(bench["id"]), "fade_s": "0.3"},
            timeout=180.0,  # the demo seeds its pipeline and runs its campaign meanwhile
        )
        ref = api._check(resp)
        run = api.post("/api/runs", {"reference_id": ref["id"], "rig_id": bench["id"]})
        done = api.wait_run(run["id"], TERMINAL, 180)
        assert done["state"] == "completed", (done["terminal_reason"], tail())
        report = api.get(f"/api/runs/{run['id']}/report")
        assert report["live_metrics"]["link"]["rig"] == "bench-emulated"
        assert report["live_metrics"]["loop_timing"]["ticks"] == 3001
        assert report["actuators"]["front"]["rmse_m"] < 1e-3
        assert set(report["response"]) >= {"wheel_pan_front_acc", "wheel_pan_rear_acc"}
        processes = _descendants(demo.pid)
        assert len(processes) >= 4, processes  # 3 workers and the emulator at least
    finally:
        api.close()
        demo.send_signal(signal.SIGKILL)  # the harshest end: no finally of the demo runs
        demo.wait()
        log.close()
    left = processes
    deadline = time.monotonic() + 30
    while (left := [p for p in left if _alive(p)]) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert left == [], f"orphans of the killed demo: {left}"
