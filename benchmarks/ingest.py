"""Ingest benchmark: throughput (MB/s) and peak memory of reading and uploading recordings.

Inputs: a generated CSV (default 200 MB: t [s] + 4 acceleration columns at 1 kHz, written
once to a cache directory, deterministic) and the Belgian-block RPC III file from
../shared/data. Every case runs in a fresh subprocess; "peak MB" is the growth of the
process's peak resident set (VmHWM) over its level after imports, so "peak /
input" says how many times the file size the ingest needed.

Cases, each against a naive baseline in the same run:
  csv   reader   server.recordings.readers.read_recording (chunked loadtxt into pre-sized arrays)
        naive    numpy.loadtxt on the whole file
        api      POST /api/recordings to a real `uvicorn` server process on a temporary SQLite
                 file, file streamed by httpx (chunked); peak measured in the server process;
                 includes parsing, quality checks, compression and the database write
  rpc3   reader   read_recording on the RPC III file (x repeats)
        naive    rpc3-file's rpc3.read (x repeats)
        api      POST /api/recordings as above

    .venv/bin/python benchmarks/ingest.py [--json] [--csv-mb 200] [--rpc-repeats 50]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
BELGIAN = ROOT.parent / "shared" / "data" / "belgian-block-rpc3" / "belgian_block_20kph_pass02.rsp"
CACHE = Path(tempfile.gettempdir()) / "roadlab-bench"

_CHILD = textwrap.dedent(
    """
    import json, sys, time
    import numpy as np

    def vm_hwm_mb():
        # per address space, fresh after exec (ru_maxrss would inherit the parent's peak)
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024

    case, path, repeats = sys.argv[1], sys.argv[2], int(sys.argv[3])
    if case == "csv_reader" or case == "rpc3_reader":
        from server.recordings.readers import read_recording
        fn = lambda: read_recording(path, path.rsplit("/", 1)[-1])
    elif case == "csv_naive":
        fn = lambda: np.loadtxt(path, delimiter=",", skiprows=1)
    elif case == "rpc3_naive":
        import warnings
        import rpc3, rpc3.rpc3 as impl
        impl.progressbar = False
        warnings.simplefilter("ignore")
        fn = lambda: rpc3.read(path)
    base = vm_hwm_mb()
    t = time.perf_counter()
    for _ in range(repeats):
        out = fn()
        del out
    seconds = time.perf_counter() - t
    print(json.dumps({"seconds": seconds, "peak_mb": vm_hwm_mb() - base}))
    """
)


def make_csv(size_mb: float) -> Path:
    """Deterministic CSV of about size_mb megabytes (cached)."""
    import numpy as np

    CACHE.mkdir(parents=True, exist_ok=True)
    path = CACHE / f"ride-{size_mb:g}MB.csv"
    if path.exists():
        return path
    rows = int(size_mb * 1e6 / 40.7)  # about 40.7 bytes per row in this format
    rng = np.random.default_rng(0)
    tmp = path.with_suffix(".tmp")
    with tmp.open("w") as fh:
        fh.write("time [s],az_front [g],az_rear [g],ax [m/s^2],ay [m/s^2]\n")
        for start in range(0, rows, 500_000):
            n = min(500_000, rows - start)
            t = (start + np.arange(n)) / 1000.0
            block = np.column_stack([t, rng.normal(0, 0.5, (n, 2)), rng.normal(0, 3, (n, 2))])
            np.savetxt(fh, block, delimiter=",", fmt=["%.3f", "%.5f", "%.5f", "%.4f", "%.4f"])
    tmp.rename(path)
    return path


def run_child(case: str, path: Path, repeats: int = 1) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, case, str(path), str(repeats)],
        capture_output=True,
        text=True,
        check=True,
        env=env,
        cwd=ROOT,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _vm_hwm_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmHWM")


def run_api(path: Path) -> dict[str, float]:
    """Upload through a real server process; peak = server VmHWM growth during the upload."""
    import httpx

    with tempfile.TemporaryDirectory() as tmp:
        port = _free_port()
        env = dict(
            os.environ,
            PYTHONPATH=str(ROOT),
            ROADLAB_DATA_DIR=tmp,
            ROADLAB_DEMO_DATA="false",
            ROADLAB_DATABASE_URL=f"sqlite:///{tmp}/bench.sqlite3",
            ROADLAB_MAX_UPLOAD_BYTES=str(2**31),
        )
        cli = [sys.executable, "-m", "roadlab_core.cli"]
        subprocess.run([*cli, "user", "add", "bench", "--role", "engineer", "--no-password"], env=env, cwd=ROOT,
                       check=True, capture_output=True)  # fmt: skip
        token = subprocess.run([*cli, "token", "create", "--user", "bench"], env=env, cwd=ROOT, check=True,
                               capture_output=True, text=True).stdout.strip()  # fmt: skip
        server = subprocess.Popen(
            [sys.executable, "-m", "roadlab_core.cli", "serve", "--host", "127.0.0.1", "--port", str(port)],
            env=env,
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            url = f"http://127.0.0.1:{port}"
            deadline = time.monotonic() + 180  # start-up imports every domain; slow on a busy machine
            while True:
                try:
                    if httpx.get(f"{url}/api/health", timeout=2).status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                if server.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("server did not start")
                time.sleep(0.2)
            base = _vm_hwm_mb(server.pid)
            t = time.perf_counter()
            with path.open("rb") as fh:
                r = httpx.post(
                    f"{url}/api/recordings",
                    files={"file": (path.name, fh)},
                    headers={"Authorization": f"Bearer {token}"},
                    timeout=600,
                )
            seconds = time.perf_counter() - t
            if r.status_code != 201:
                raise RuntimeError(f"upload failed: {r.status_code} {r.text[:200]}")
            return {"seconds": seconds, "peak_mb": _vm_hwm_mb(server.pid) - base}
        finally:
            server.terminate()
            server.wait(timeout=30)


def measure(csv_mb: float, rpc_repeats: int) -> list[dict[str, Any]]:
    csv = make_csv(csv_mb)
    results: list[dict[str, Any]] = []
    plans = [
        ("csv", "naive", lambda: run_child("csv_naive", csv), csv, 1),
        ("csv", "reader", lambda: run_child("csv_reader", csv), csv, 1),
        ("csv", "api", lambda: run_api(csv), csv, 1),
        ("rpc3", "naive", lambda: run_child("rpc3_naive", BELGIAN, rpc_repeats), BELGIAN, rpc_repeats),
        ("rpc3", "reader", lambda: run_child("rpc3_reader", BELGIAN, rpc_repeats), BELGIAN, rpc_repeats),
        ("rpc3", "api", lambda: run_api(BELGIAN), BELGIAN, 1),
    ]
    naive_mb_s: dict[str, float] = {}
    for fmt, case, fn, path, repeats in plans:
        got = fn()
        size_mb = path.stat().st_size / 1e6
        mb_s = size_mb * repeats / got["seconds"]
        if case == "naive":
            naive_mb_s[fmt] = mb_s
        results.append(
            {
                "format": fmt,
                "case": case,
                "input_mb": round(size_mb, 2),
                "repeats": repeats,
                "seconds": round(got["seconds"], 3),
                "mb_per_s": round(mb_s, 1),
                "peak_mb": round(got["peak_mb"], 1),
                "peak_over_input": round(got["peak_mb"] / size_mb, 2),
                "speed_vs_naive": round(mb_s / naive_mb_s[fmt], 2),
            }
        )
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--csv-mb", type=float, default=200.0, help="size of the generated CSV [MB]")
    parser.add_argument("--rpc-repeats", type=int, default=50, help="reads of the 0.9 MB RPC file per timing")
    args = parser.parse_args(argv)
    if not BELGIAN.exists():
        print(f"error: {BELGIAN} not found", file=sys.stderr)
        return 2
    results = measure(args.csv_mb, args.rpc_repeats)
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    cols = [
        "format",
        "case",
        "input_mb",
        "repeats",
        "seconds",
        "mb_per_s",
        "peak_mb",
        "peak_over_input",
        "speed_vs_naive",
    ]
    widths = [max(len(c), *(len(str(r[c])) for r in results)) for c in cols]
    print("  ".join(c.ljust(w) for c, w in zip(cols, widths, strict=True)))
    for r in results:
        print("  ".join(str(r[c]).ljust(w) for c, w in zip(cols, widths, strict=True)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
