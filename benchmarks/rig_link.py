"""Rig link benchmark: the udp worker's 1 kHz loop timing, and how fast the rig nulls its valves when a worker dies.

Real processes: `roadlab serve` (temporary SQLite), `roadlab rig-emulator`, and `roadlab worker
--rig udp://...` executing one `--seconds`-long run per scenario; the loop timing is the run
report's `live_metrics.loop_timing` (period p50/p99/p99.9, late and missed cycles):

- baseline: idle machine, the loop thread at normal priority (no --rt-priority);
- idle: the loop thread at SCHED_FIFO (--rt-priority 10) where the OS allows;
- live view: as idle, with the worker's viser live view on and a websocket client connected;
- server load: as idle, while a separate process hammers the server's API (4 threads).

Then the watchdog kill test at scale: `--kills` times a commanding process (tests/e2e/link_commander.py,
what the rig sees of a worker) is SIGKILLed at a random moment while it drives the valves;
the emulator's null events give the latency from the kill (and from the last command) to the
valves at null. The machine is shared: the load generator runs at nice 10; the loops that are
measured ask for SCHED_FIFO.

    .venv/bin/python benchmarks/rig_link.py [--seconds 60] [--kills 1000] [--cylinder differential|double-rod] [--json]

The emulator plays `--cylinder` (default: the simulated rig's default) and the udp rig's geometry
says the same cylinder (the controllers are built from it).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from roadlab_core.rig_description import DEFAULTS  # noqa: E402
from tests.e2e.harness import REPO, Api, ServerProcess, WorkerProcess, free_port, reference_csv  # noqa: E402
from tests.e2e.rig_link import Commanders, kill_a_driving_worker, start_emulator  # noqa: E402

TERMINAL = {"completed", "failed", "aborted", "interrupted"}

_LOAD = """
import sys, threading, httpx
url, token = sys.argv[1], sys.argv[2]
def hammer():
    with httpx.Client(base_url=url, timeout=30, headers={"Authorization": "Bearer " + token}) as c:
        while True:
            for path in ("/api/rigs", "/api/runs?limit=50", "/api/health", "/api/references"):
                c.get(path)
for _ in range(4):
    threading.Thread(target=hammer, daemon=True).start()
threading.Event().wait()
"""

_VIEWER = """
import sys
from websockets.sync.client import connect
with connect(sys.argv[1], max_size=None) as ws:
    while True:
        ws.recv()
"""


def _scenario(lab_api: Api, server: ServerProcess, rig: dict[str, Any], ref_id: int, address: str, name: str,
              extra: list[str], seconds: float) -> dict[str, Any]:  # fmt: skip
    helpers: list[subprocess.Popen[bytes]] = []
    viser_port = free_port()
    view = ["--viser-port", str(viser_port)] if name == "live view" else ["--no-viser"]
    cmd = [
        sys.executable,
        "-m",
        "roadlab_core.cli",
        "worker",
        "--server",
        server.url,
        "--rig-name",
        rig["name"],
    ]
    cmd += ["--rig", f"udp://{address}", "--max-runs", "1", *view, *extra]
    log_path = server.workdir / f"worker-{name.replace(' ', '-')}.log"
    with open(log_path, "wb") as log:
        worker = WorkerProcess(
            subprocess.Popen(
                cmd,
                cwd=REPO,
                env={**server.env(), "ROADLAB_TOKEN": server.worker_token(rig["name"])},
                stdout=log,
                stderr=subprocess.STDOUT,
            ),
            log_path,
        )
    run = lab_api.post("/api/runs", {"reference_id": ref_id, "rig_id": rig["id"]})
    try:
        deadline = time.monotonic() + 120
        while lab_api.run(run["id"])["state"] != "running":
            if time.monotonic() > deadline:
                raise RuntimeError(f"{name}: the run never started: {worker.log()[-2000:]}")
            time.sleep(0.1)
        if name == "live view":
            viewer = [sys.executable, "-c", _VIEWER, f"ws://127.0.0.1:{viser_port}"]
            helpers.append(subprocess.Popen(viewer, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        if name == "server load":
            load = ["nice", "-n", "10", sys.executable, "-c", _LOAD, server.url, server.create_admin()]
            helpers.append(subprocess.Popen(load, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        done = lab_api.wait_run(run["id"], TERMINAL, seconds + 120)
    finally:
        for h in helpers:
            h.kill()
            h.wait()
        worker.kill()
    report = lab_api.get(f"/api/runs/{run['id']}/report")
    timing = report["live_metrics"].get("loop_timing", {})
    link = report["live_metrics"].get("link", {})
    return {
        "scenario": name,
        "state": done["state"],
        "reason": done["terminal_reason"],
        "ticks": timing.get("ticks"),
        "period_us": timing.get("period_us"),
        "jitter_us": timing.get("jitter_us"),
        "late": timing.get("late"),
        "missed": timing.get("missed"),
        "missing_measurements": link.get("missing_ticks"),
        "rt_granted": (timing.get("real_time") or {}).get("rt_priority"),
        "rmse_front_m": ((report.get("actuators") or {}).get("front") or {}).get("rmse_m"),  # None: too short
    }


def _kills(n: int, seed: int, double_rod: bool) -> dict[str, Any]:
    emu = start_emulator(*_plant_args(double_rod))
    rng = random.Random(seed)
    commanders = Commanders(emu.address)
    try:
        events = [kill_a_driving_worker(emu, commanders, 0.3 if i % 2 else -0.3, rng) for i in range(n)]
    finally:
        commanders.close()
        emu.kill()
    k = np.array([e["since_kill_s"] for e in events]) * 1e3
    c = np.array([e["since_last_command_s"] for e in events]) * 1e3
    late = np.array([e["cycle_late_s"] for e in events]) * 1e3
    return {
        "kills": n,
        "nulled": len(events),
        "since_kill_ms": {q: float(np.percentile(k, p)) for q, p in (("p50", 50), ("p99", 99), ("max", 100))},
        "since_last_command_ms": {
            q: float(np.percentile(c, p)) for q, p in (("p50", 50), ("p99", 99), ("max", 100))
        },
        "emulator_cycle_late_ms": {
            q: float(np.percentile(late, p)) for q, p in (("p50", 50), ("p99", 99), ("max", 100))
        },
        "from_the_cycle_deadline_ms": {
            q: float(np.percentile(c - late, p)) for q, p in (("p50", 50), ("p99", 99), ("max", 100))
        },
        "watchdog_ms": 20.0,
        "stalled": int(sum(e["stalled"] for e in events)),
    }


def _plant_args(double_rod: bool) -> list[str]:
    return ["--plant", f"double_rod={str(double_rod).lower()}"]


def print_table(results: dict[str, Any]) -> None:
    """The table of a run's results (also from a saved --json output)."""
    seconds = results.get("seconds", 60.0)
    cylinder = results.get("cylinder", "?")
    print(f"rig link loop at 1 kHz, {seconds:.0f} s per scenario, {cylinder} cylinder "
          f"({results['machine']['cpus']} CPUs, load {results['machine']['load_avg_1min']:.1f} at start)")  # fmt: skip
    print(f"{'scenario':<28} {'state':<10} {'p50 us':>8} {'p99 us':>8} {'p99.9 us':>9} {'max us':>9} "
          f"{'late':>6} {'missed':>7} {'no meas':>8} {'SCHED_FIFO':>10} {'p99.9/base':>10}")  # fmt: skip
    base = ((results["loop"][0]["period_us"] or {}).get("p99_9") if results["loop"] else None) or float("nan")
    for r in results["loop"]:
        p = r["period_us"] or {}
        why = f"  ({r['reason'][:90]})" if r["state"] != "completed" and r["reason"] else ""
        print(
            f"{r['scenario']:<28} {r['state']:<10} {p.get('p50', float('nan')):>8.1f} {p.get('p99', float('nan')):>8.1f} "
            f"{p.get('p99_9', float('nan')):>9.1f} {p.get('max', float('nan')):>9.1f} {r['late']!s:>6} {r['missed']!s:>7} "
            f"{r['missing_measurements']!s:>8} {r['rt_granted']!s:>10} {p.get('p99_9', float('nan')) / base:>10.3f}{why}"
        )
    k = results["kills"]
    print(f"\nvalve-null latency over {k['kills']} worker kills (rig watchdog {k['watchdog_ms']:.0f} ms): "
          f"{k['nulled']} nulled; {k.get('stalled', 0)} more commanders stalled past the watchdog before "
          "their kill and were nulled live (replaced, not timed)")  # fmt: skip
    for key in (
        "since_kill_ms",
        "since_last_command_ms",
        "emulator_cycle_late_ms",
        "from_the_cycle_deadline_ms",
    ):
        if key in k:
            v = k[key]
            ratio = v["max"] / k["watchdog_ms"]
            print(
                f"  {key:<28} p50 {v['p50']:6.2f}  p99 {v['p99']:6.2f}  max {v['max']:6.2f}  max/watchdog {ratio:5.2f}"
            )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="length of each scenario's run [s]")
    parser.add_argument("--kills", type=int, default=1000, help="worker kills in the watchdog test")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--kills-only", action="store_true", help="only the watchdog kill test")
    parser.add_argument(
        "--cylinder",
        choices=("differential", "double-rod"),
        default="double-rod" if DEFAULTS["double_rod"] else "differential",
        help="the cylinder the emulator plays and the udp rig's geometry states (default: the sim rig's default)",
    )
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--table", metavar="FILE", help="print the table of a saved --json output and exit")
    args = parser.parse_args()
    if args.table:
        print_table(json.loads(Path(args.table).read_text()))
        return 0
    args.double_rod = args.cylinder == "double-rod"
    results: dict[str, Any] = {"machine": {"cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0]}}
    results["cylinder"] = args.cylinder
    results["loop"] = [] if args.kills_only else _loops(args)
    results["kills"] = _kills(args.kills, args.seed, args.double_rod)
    results["seconds"] = args.seconds
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        print_table(results)
    return 0


def _loops(args: argparse.Namespace) -> list[dict[str, Any]]:
    with tempfile.TemporaryDirectory(prefix="roadlab-bench-link-") as tmp:
        server = ServerProcess(
            Path(tmp), lease_seconds=60.0
        )  # a busy server may take long to serve a minute of reference
        server.start()
        api = server.api()
        api.http.timeout = httpx.Timeout(600.0)  # a minute-long run's report on a busy machine
        emu = start_emulator(*_plant_args(args.double_rod))
        try:
            body = {"name": "bench-link", "kind": "udp", "link_address": emu.address}
            rig = api.post("/api/rigs", {**body, "geometry": {"double_rod": args.double_rod}})
            resp = api.http.post(
                "/api/references/upload",
                files={"file": ("r.csv", reference_csv(args.seconds, amp_m=0.005, f_hz=1.0), "text/csv")},
                data={"rig_id": str(rig["id"]), "fade_s": "0.5"},
                timeout=600.0,  # shaping a minute of reference on a busy machine
            )
            ref = api._check(resp)
            scenarios = [
                ("baseline (normal priority)", []),
                ("idle", ["--rt-priority", "10"]),
                ("live view", ["--rt-priority", "10"]),
                ("server load", ["--rt-priority", "10"]),
            ]
            out = []
            for name, extra in scenarios:
                try:
                    out.append(_scenario(api, server, rig, ref["id"], emu.address, name, extra, args.seconds))
                except (RuntimeError, httpx.HTTPError, AssertionError) as exc:  # the table says so
                    out.append({"scenario": name, "state": "error", "reason": str(exc)[:300], "period_us": None,
                                "late": None, "missed": None, "missing_measurements": None, "rt_granted": None})  # fmt: skip
                print(f"{name}: {out[-1]['state']}", file=sys.stderr, flush=True)
            return out
        finally:
            emu.kill()
            api.close()
            server.stop()


if __name__ == "__main__":
    raise SystemExit(main())
