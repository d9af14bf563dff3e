"""Load benchmark (issue 15): does one request or many clients stop the server? Bounded, loopback.

Real `roadlab serve` processes (tests/e2e/harness.py) on a temporary SQLite file and, side by side,
on PostgreSQL (127.0.0.1:5432, database `test`, a fresh schema; skipped with a note if absent):

1. /api/health latency while heavy work runs: a K = 1500 fit of a 60 s record and the upload of a
   2000 s displacement table (both queued with ?async=true, i.e. as background jobs; the measurement
   starts before they are sent, so receiving the upload counts), against the idle server in the same
   run (baseline). Target: p99 <= 100 ms.
2. Concurrency: C clients (threads in 4 client processes) for --seconds each, mixing reads
   (/api/health, /api/runs, /api/rigs) with writes (POST /api/rigs, one in four requests), at
   C = 1, 8, 64: throughput, p50/p99 latency, 5xx. Target: no 5xx and throughput at 64 not
   collapsing (>= half of that at 8).

    .venv/bin/python benchmarks/server_load.py [--seconds 8] [--clients 1 8 64] [--no-postgres] [--json]

The load generator shares the machine's cores with the server: numbers are lower bounds.
"""

from __future__ import annotations

import argparse
import io
import json
import multiprocessing
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path
from typing import Any

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.e2e.harness import ServerProcess  # noqa: E402

POSTGRES_URL = os.environ.get(
    "ROADLAB_TEST_POSTGRES_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test"
)
CLIENT_PROCESSES = 4


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def _token_for(server: ServerProcess) -> str | None:
    """An admin API token made with the CLI (None on a server without access control)."""
    env = server.env()

    def cli(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "roadlab_core.cli", *args],
            cwd=ROOT,
            env=env,
            input=stdin,
            capture_output=True,
            text=True,
            timeout=120,
        )

    if cli("token", "--help").returncode != 0:
        return None
    cli("user", "add", "bench", "--role", "admin", "--password-stdin", stdin="bench-password\n")
    made = cli("token", "create", "--user", "bench")
    return made.stdout.strip() or None


def _headers(token: str | None) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"} if token else {}


def _recording_csv(duration_s: float, rate_hz: float = 256.0) -> bytes:
    t = np.arange(int(duration_s * rate_hz)) / rate_hz
    rng = np.random.default_rng(15)
    y = sum(np.cos(2 * np.pi * f * t + f) for f in (1.3, 3.1, 7.7, 12.9, 19.4)) + rng.normal(0, 0.3, t.size)
    buf = io.StringIO()
    buf.write("t [s],az [m/s^2]\n")
    np.savetxt(buf, np.column_stack([t, y]), delimiter=",", fmt="%.6f")
    return buf.getvalue().encode()


def _table_csv(duration_s: float) -> bytes:
    t = np.arange(int(duration_s * 1000) + 1) / 1000.0
    ramp = np.clip(np.minimum(t, duration_s - t) / 2.0, 0, 1)  # 2 s fades at both ends
    x = 0.01 * ramp * np.sin(2 * np.pi * 1.1 * t)
    buf = io.StringIO()
    buf.write("t,x_front,x_rear\n")
    np.savetxt(buf, np.column_stack([t, x, x]), delimiter=",", fmt="%.6f")
    return buf.getvalue().encode()


def _health_latencies(url: str, token: str | None, seconds: float, rate_hz: float = 20.0) -> list[float]:
    out: list[float] = []
    with httpx.Client(base_url=url, timeout=30, headers=_headers(token)) as http:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            started = time.perf_counter()
            r = http.get("/api/health")
            out.append(time.perf_counter() - started)
            assert r.status_code == 200, r.text
            time.sleep(max(0.0, 1.0 / rate_hz - out[-1]))
    return out


def heavy_work(url: str, token: str | None, seconds: float) -> dict[str, Any]:
    """/api/health idle, then while a K = 1500 fit and a 2000 s table upload run as jobs."""
    idle = _health_latencies(url, token, min(seconds, 5.0))
    with httpx.Client(base_url=url, timeout=300, headers=_headers(token)) as http:
        r = http.post(
            "/api/recordings",
            files={"file": ("long.csv", _recording_csv(60.0), "text/csv")},
            data={"name": "60 s"},
        )
        assert r.status_code == 201, r.text
        rec = r.json()["id"]
        table = _table_csv(2000.0)
        # the clock of the busy measurement runs from before the submissions: receiving the upload
        # (a 2000 s table is ~60 MB of CSV) is part of the heavy work, not only its job
        busy: list[float] = []
        sampler = threading.Thread(
            target=lambda: busy.extend(_health_latencies(url, token, seconds)), name="health-sampler"
        )
        sampler.start()
        t0 = time.monotonic()
        fit = http.post(f"/api/recordings/{rec}/fits?async=true", json={"channel": "az", "k": 1500})
        upload = http.post(
            "/api/references/upload?async=true",
            files={"file": ("2000s.csv", table, "text/csv")},
            data={"name": "2000 s table"},
        )
        submit_s = time.monotonic() - t0
        jobs = [resp.json() for resp in (fit, upload) if resp.status_code == 202]
        sampler.join()
        states = [http.get(j["url"]).json() for j in jobs]
        running_at_end = sum(1 for st in states if st["state"] == "running")
        for j in jobs:  # leave the machine idle for the next measurement
            http.post(f"{j['url']}/cancel")
    return {
        "idle_p50_ms": 1e3 * _percentile(idle, 50),
        "idle_p99_ms": 1e3 * _percentile(idle, 99),
        "busy_p50_ms": 1e3 * _percentile(busy, 50),
        "busy_p99_ms": 1e3 * _percentile(busy, 99),
        "busy_max_ms": 1e3 * max(busy),
        "busy_requests": len(busy),
        "busy_p99_ratio": _percentile(busy, 99) / _percentile(idle, 99),
        "jobs_running_at_end": running_at_end,
        "submit_s": submit_s,
        "fit_status": fit.status_code,
        "upload_status": upload.status_code,
        "jobs": [{"kind": s["kind"], "state": s["state"], "progress": s["progress"]} for s in states],
    }


def _client_process(
    url: str, token: str | None, threads: int, seconds: float, go: Any, ready: Any, tag: str, out: Any
) -> None:
    # Each thread's HTTP client (an SSL context each: tens of ms of CPU) is built before the clock
    # starts: with 64 clients that was seconds of the window on a 2-core machine (an artifact).
    https = [httpx.Client(base_url=url, timeout=60, headers=_headers(token)) for _ in range(threads)]
    ready.put(tag)  # imports and clients done: the clock starts once every client process is here
    go.wait()
    start_at = time.time()
    lat: list[float] = []
    codes: dict[int, int] = {}
    lock = threading.Lock()

    def client(index: int) -> None:
        paths = ["/api/health", "/api/runs", "/api/rigs"]
        with https[index] as http:
            k = 0
            while time.time() < start_at + seconds:
                k += 1
                started = time.perf_counter()
                try:
                    if k % 4 == 0:
                        r = http.post("/api/rigs", json={"name": f"{tag}-{index}-{k}", "kind": "sim"})
                    else:
                        r = http.get(paths[k % 3])
                    code = r.status_code
                except httpx.HTTPError:
                    code = 599
                with lock:
                    lat.append(time.perf_counter() - started)
                    codes[code] = codes.get(code, 0) + 1

    ts = [threading.Thread(target=client, args=(i,)) for i in range(threads)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    out.put((lat, codes))


def concurrency(url: str, token: str | None, clients: int, seconds: float) -> dict[str, Any]:
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    procs = min(CLIENT_PROCESSES, clients)
    go, ready = ctx.Event(), ctx.Queue()  # the clock starts when every client process is up
    tag = uuid.uuid4().hex[:6]
    ps = []
    for p in range(procs):
        threads = clients // procs + (1 if p < clients % procs else 0)
        ps.append(
            ctx.Process(
                target=_client_process, args=(url, token, threads, seconds, go, ready, f"{tag}{p}", queue)
            )
        )
    for p in ps:
        p.start()
    for _ in ps:
        ready.get(timeout=300)
    go.set()
    lat: list[float] = []
    codes: dict[int, int] = {}
    for _ in ps:
        part_lat, part_codes = queue.get(timeout=seconds + 120)
        lat += part_lat
        for c, n in part_codes.items():
            codes[c] = codes.get(c, 0) + n
    for p in ps:
        p.join()
    return {
        "clients": clients,
        "requests": len(lat),
        "req_per_s": len(lat) / seconds,
        "p50_ms": 1e3 * _percentile(lat, 50),
        "p99_ms": 1e3 * _percentile(lat, 99),
        "errors_5xx": sum(n for c, n in codes.items() if c >= 500),
        "statuses": {str(c): n for c, n in sorted(codes.items())},
    }


def _postgres_schema() -> tuple[str, str] | None:
    try:
        import psycopg

        base = POSTGRES_URL.replace("+psycopg", "")
        schema = f"bench_{uuid.uuid4().hex[:10]}"
        with psycopg.connect(base, autocommit=True, connect_timeout=3) as conn:
            conn.execute(f'CREATE SCHEMA "{schema}"')
        sep = "&" if "?" in POSTGRES_URL else "?"
        return f"{POSTGRES_URL}{sep}options=-csearch_path%3D{schema}", schema
    except Exception as exc:
        print(f"PostgreSQL not measured: {exc.__class__.__name__}: {exc}", file=sys.stderr)
        return None


def _drop_schema(schema: str) -> None:
    import psycopg

    with psycopg.connect(POSTGRES_URL.replace("+psycopg", ""), autocommit=True) as conn:
        conn.execute(f'DROP SCHEMA "{schema}" CASCADE')


def measure(backend: str, workdir: Path, args: argparse.Namespace) -> dict[str, Any]:
    # two job processes, so the fit and the table upload compute at the same time
    env: dict[str, str] = {"ROADLAB_LEASE_SECONDS": "15", "ROADLAB_JOB_WORKERS": "2"}
    schema = None
    if backend == "postgresql":
        made = _postgres_schema()
        if made is None:
            return {"backend": backend, "skipped": True}
        env["ROADLAB_DATABASE_URL"], schema = made
    server = ServerProcess(workdir / backend, env_extra=env)
    server.start(timeout_s=300.0)  # a loaded machine imports the numerics slowly
    try:
        token = _token_for(server)
        result: dict[str, Any] = {"backend": backend}
        result["heavy"] = heavy_work(server.url, token, args.seconds)
        time.sleep(2.0)
        result["concurrency"] = [concurrency(server.url, token, c, args.seconds) for c in args.clients]
        return result
    finally:
        server.stop()
        if schema:
            _drop_schema(schema)


def _table(results: list[dict[str, Any]]) -> str:
    lines = [
        "/api/health while a K = 1500 fit and a 2000 s reference upload run (jobs); target p99 < 100 ms",
        "",
    ]
    lines.append(
        "| backend | idle p50 [ms] | idle p99 [ms] | busy p50 [ms] | busy p99 [ms] | busy p99 / idle p99"
        " | busy max [ms] | requests | jobs still running at the end |"
    )
    lines.append("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in results:
        if r.get("skipped"):
            lines.append(f"| {r['backend']} | not measured | | | | | | | |")
            continue
        h = r["heavy"]
        lines.append(
            f"| {r['backend']} | {h['idle_p50_ms']:.1f} | {h['idle_p99_ms']:.1f} | {h['busy_p50_ms']:.1f}"
            f" | {h['busy_p99_ms']:.1f} | {h['busy_p99_ratio']:.2f} | {h['busy_max_ms']:.1f}"
            f" | {h['busy_requests']} | {h['jobs_running_at_end']} of 2 |"
        )
    lines += ["", "Concurrent clients (3 reads : 1 write); ratios against 1 client in the same run", ""]
    lines.append("| backend | clients | req/s | req/s vs 1 client | p50 [ms] | p99 [ms] | 5xx |")
    lines.append("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in results:
        runs = r.get("concurrency", [])
        base = next((c["req_per_s"] for c in runs if c["clients"] == 1), runs[0]["req_per_s"] if runs else 1)
        for c in runs:
            lines.append(
                f"| {r['backend']} | {c['clients']} | {c['req_per_s']:.0f} | {c['req_per_s'] / base:.2f}"
                f" | {c['p50_ms']:.1f} | {c['p99_ms']:.1f} | {c['errors_5xx']} |"
            )
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=8.0, help="length of each measurement [s]")
    parser.add_argument("--clients", type=int, nargs="+", default=[1, 8, 64])
    parser.add_argument("--no-postgres", action="store_true")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    workdir = Path(tempfile.mkdtemp(prefix="roadlab-load-"))
    try:
        backends = ["sqlite"] + ([] if args.no_postgres else ["postgresql"])
        results = [measure(b, workdir, args) for b in backends]
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    print(json.dumps(results, indent=2) if args.json else _table(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
