"""Throughput benchmark: runs per minute with simulated-rig workers, and report-read latency while runs complete.

Real processes: one `roadlab serve` on a temporary SQLite file and 1 or 2 `roadlab worker --rig sim`
processes on one simulated rig pool (as fast as the simulator allows). Each scenario queues
`--runs` runs of the same `--duration`-second reference and times from the first claim to the
last completion (workers are up and compiled before the clock starts). Meanwhile a reader
thread loops over `GET /api/runs/{id}/report` of already completed runs and records latencies.
Baseline in the same run: the report reads on the idle server (no workers), and 1 worker vs 2.

    .venv/bin/python benchmarks/throughput.py [--runs 30] [--duration 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.e2e.harness import Api, ServerProcess, reference_csv, start_worker, wait_for  # noqa: E402

TERMINAL = {"completed", "failed", "aborted", "interrupted"}


class Reader(threading.Thread):
    """Reads run reports in a loop (one HTTP client, sequential) and records each latency [s]."""

    def __init__(self, url: str, run_ids: list[int], token: str) -> None:
        super().__init__(daemon=True)
        self.http = httpx.Client(base_url=url, timeout=30.0, headers={"Authorization": f"Bearer {token}"})
        self.run_ids = run_ids  # shared list, appended to as runs complete
        self.latencies: list[float] = []
        self.errors = 0
        self.stop = threading.Event()

    def run(self) -> None:
        k = 0
        while not self.stop.is_set():
            if not self.run_ids:
                time.sleep(0.01)
                continue
            run_id = self.run_ids[k % len(self.run_ids)]
            k += 1
            t0 = time.perf_counter()
            resp = self.http.get(f"/api/runs/{run_id}/report")
            dt = time.perf_counter() - t0
            if resp.status_code == 200:
                self.latencies.append(dt)
            else:
                self.errors += 1


def _percentiles(lat: list[float]) -> dict[str, float | None]:
    if not lat:
        return {"p50_ms": None, "p99_ms": None}
    a = np.asarray(lat) * 1e3
    return {"p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99))}


def scenario(
    server: ServerProcess,
    api: Api,
    name: str,
    workers: int,
    runs: int,
    ref_id: int,
    rig: dict,
    seed_ids: list[int],
) -> dict[str, Any]:
    procs = [start_worker(server, rig["name"], tag=f"-{name}-{i}") for i in range(workers)]
    try:
        # workers up (registered, kernels compiled) before the clock starts
        wait_for(lambda: all("registered as worker" in p.log() for p in procs), 120, "workers to register")
        completed: list[int] = list(seed_ids)
        reader = Reader(server.url, completed, server.create_admin())
        reader.start()
        t0 = time.monotonic()
        ids = [
            api.post("/api/runs", {"reference_id": ref_id, "rig_id": rig["id"]})["id"] for _ in range(runs)
        ]
        pending = set(ids)
        states: dict[int, str] = {}
        while pending:
            for item in api.get("/api/runs", params={"rig_id": rig["id"], "limit": 500})["items"]:
                if item["id"] in pending and item["state"] in TERMINAL:
                    pending.discard(item["id"])
                    states[item["id"]] = item["state"]
                    if item["state"] == "completed":
                        completed.append(item["id"])
            if time.monotonic() - t0 > 600:
                raise RuntimeError(f"{len(pending)} runs did not finish in 10 min")
            time.sleep(0.05)
        wall = time.monotonic() - t0
        reader.stop.set()
        reader.join()
        ok = sum(1 for s in states.values() if s == "completed")
        return {
            "scenario": name,
            "workers": workers,
            "runs": runs,
            "completed": ok,
            "wall_s": wall,
            "runs_per_min": 60.0 * ok / wall,
            "report_reads": len(reader.latencies),
            "read_errors": reader.errors,
            **_percentiles(reader.latencies),
        }
    finally:
        for p in procs:
            p.signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(30)
            except Exception:
                p.kill()


def idle_reads(server: ServerProcess, run_ids: list[int], seconds: float) -> dict[str, Any]:
    reader = Reader(server.url, list(run_ids), server.create_admin())
    reader.start()
    time.sleep(seconds)
    reader.stop.set()
    reader.join()
    return {
        "scenario": "idle server (baseline)",
        "workers": 0,
        "runs": 0,
        "completed": 0,
        "wall_s": seconds,
        "runs_per_min": None,
        "report_reads": len(reader.latencies),
        "read_errors": reader.errors,
        **_percentiles(reader.latencies),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=30, help="runs per scenario (default %(default)s)")
    parser.add_argument(
        "--duration", type=float, default=5.0, help="reference duration [s] (default %(default)s)"
    )
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    args = parser.parse_args(argv)
    if args.runs < 1 or not 1.0 <= args.duration <= 120.0:
        parser.error("--runs must be >= 1 and --duration within 1..120 s")

    with tempfile.TemporaryDirectory(prefix="roadlab-bench-") as tmp:
        server = ServerProcess(Path(tmp), lease_seconds=15.0)
        server.start()
        api = server.api()
        try:
            rig = api.post("/api/rigs", {"name": "sim-bench", "kind": "sim"})
            ref = api._check(
                api.http.post(
                    "/api/references/upload",
                    files={"file": ("ref.csv", reference_csv(args.duration), "text/csv")},
                    data={"rig_id": str(rig["id"]), "fade_s": "0.5"},
                )
            )
            # a few completed runs so that report reads have something to read from the start
            warm = scenario(server, api, "warm-up", 1, 3, ref["id"], rig, [])
            seed_ids = [
                r["id"]
                for r in api.get("/api/runs", params={"rig_id": rig["id"]})["items"]
                if r["state"] == "completed"
            ]
            results = [idle_reads(server, seed_ids, 5.0)]
            results.append(scenario(server, api, "1 worker", 1, args.runs, ref["id"], rig, seed_ids))
            results.append(scenario(server, api, "2 workers", 2, args.runs, ref["id"], rig, seed_ids))
            del warm
        finally:
            api.close()
            server.stop()

    meta = {
        "reference_duration_s": args.duration,
        "loop_rate_hz": 1000.0,
        "database": "sqlite (temporary file, WAL)",
        "report_bytes_note": "each read returns the full run report JSON (metrics, spectra, histograms)",
    }
    if args.json:
        print(json.dumps({"meta": meta, "results": results}, indent=2))
        return 0
    print(f"Throughput, simulated rig, {args.duration:g} s references at 1 kHz, SQLite")
    print(
        f"{'scenario':<24} {'workers':>7} {'runs':>5} {'done':>5} {'wall s':>8} {'runs/min':>9} {'reads':>6} {'p50 ms':>8} {'p99 ms':>8}"
    )
    for r in results:
        rpm = f"{r['runs_per_min']:.1f}" if r["runs_per_min"] is not None else "-"
        p50 = f"{r['p50_ms']:.1f}" if r["p50_ms"] is not None else "-"
        p99 = f"{r['p99_ms']:.1f}" if r["p99_ms"] is not None else "-"
        print(
            f"{r['scenario']:<24} {r['workers']:>7} {r['runs']:>5} {r['completed']:>5} {r['wall_s']:>8.1f} "
            f"{rpm:>9} {r['report_reads']:>6} {p50:>8} {p99:>8}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
