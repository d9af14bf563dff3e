"""Loop-speed benchmark: simulated seconds per CPU second of the compiled closed loop, this checkout vs a base commit.

The whole two-actuator rig with bike (default `PlantParams`, every default imperfection), ISO 8608
class C at 30 km/h (`--duration` s, seed 1), sensor noise seed 3, one process per measurement.
The base commit (`--base`, default main) is checked out into a temporary `git worktree` and run
from there; base and this checkout alternate, `--rounds` times per controller, each process timing
`--repeats` runs of the kernel in CPU time (`time.process_time`, the process's own core time: the
machine may be shared), and the best of all of them counts. Both sides run the same reference,
noise and controller; the table says whether their results are identical (a SHA-256 over every
recorded channel and the final plant, controller and supervisor states).

`--cold` also measures the cold numba compile of the closed-loop kernel (one kernel serves every
controller kind, so once per side, with the first controller): a fresh NUMBA_CACHE_DIR, CPU time of
the first session (compiling it) minus that of a second one.

    nice -n 10 .venv/bin/python benchmarks/loop_speed.py [--base REV] [--controllers pid-dp,backstepping,adaptive]
        [--duration 30] [--rounds 3] [--repeats 3] [--cold] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent

# Runs inside a child interpreter whose sys.path starts with the tree under test.
CHILD = r"""
import hashlib, json, sys, time
import numpy as np
t_start = time.process_time()
from rig_worker.controllers.presets import PRESETS
from rig_worker.plant.params import PlantParams
from rig_worker.sim.road_reference import road_reference
from rig_worker.sim.session import SimulatedRigSession

name, duration, repeats = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
ref, _ = road_reference("C", 30 / 3.6, duration, seed=1)
plant = PlantParams()
c0 = time.process_time()
SimulatedRigSession(ref, plant, PRESETS[name], seed=3)  # compiles (or loads) the kernel
first = time.process_time() - c0
c0 = time.process_time()
SimulatedRigSession(ref, plant, PRESETS[name], seed=3)
second = time.process_time() - c0
best = float("inf")
for _ in range(repeats):
    s = SimulatedRigSession(ref, plant, PRESETS[name], seed=3)
    noise = s._rng.standard_normal((s.t_s.size, 6))
    c0 = time.process_time()
    done, status = s._run_kernel(0, s.t_s.size, noise)
    best = min(best, time.process_time() - c0)
h = hashlib.sha256()
for a in (s._rec_ref, s._rec_meas, s._rec_u, s._rec_theta, s._rec_x_true, s._rec_resp,
          s._y, s._cstate, s.supervisor, s._udelay, s._pfilt):
    h.update(np.ascontiguousarray(a).tobytes())
print(json.dumps({"controller": name, "cpu_s": best, "simulated_s": done * s.dt_s, "status": int(status),
                  "digest": h.hexdigest(), "compile_s": first - second}))
"""


def _child(
    tree: Path, controller: str, duration: float, repeats: int, cache_dir: str | None
) -> dict[str, Any]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run(
        [sys.executable, "-c", CHILD, controller, str(duration), str(repeats)],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if out.returncode != 0:
        raise RuntimeError(f"{tree} {controller} failed:\n{out.stderr[-3000:]}")
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="main", help="git revision to compare against (default %(default)s)")
    ap.add_argument(
        "--base-tree",
        type=Path,
        help="an existing checkout of the base to use instead (its numba cache stays warm)",
    )
    ap.add_argument("--controllers", default="pid-dp,backstepping,adaptive")
    ap.add_argument("--duration", type=float, default=30.0, help="reference length [s] (default %(default)s)")
    ap.add_argument("--rounds", type=int, default=3, help="alternating processes per side and controller")
    ap.add_argument("--repeats", type=int, default=3, help="timed kernel runs per process")
    ap.add_argument("--cold", action="store_true", help="also measure the cold compile (fresh numba cache)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if not (3.0 <= args.duration <= 600.0 and args.rounds >= 1 and args.repeats >= 1):
        ap.error("--duration must be within 3..600 s, --rounds and --repeats >= 1")
    controllers = [c for c in args.controllers.split(",") if c]
    with tempfile.TemporaryDirectory(prefix="roadlab-loop-speed-") as tmp:
        base_tree = args.base_tree.resolve() if args.base_tree else Path(tmp) / "base"
        if not args.base_tree:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(base_tree), args.base],
                check=True,
            )
        try:
            sides = {"base": base_tree, "this": ROOT}
            rows = []
            cold: dict[str, float] = {}
            if args.cold:  # one kernel serves every controller kind: compiled once per side
                for side, tree in sides.items():
                    fresh = tempfile.mkdtemp(prefix=f"nb-{side}-", dir=tmp)
                    cold[side] = _child(tree, controllers[0], 3.0, 1, fresh)["compile_s"]
            for name in controllers:
                runs: dict[str, list[dict[str, Any]]] = {"base": [], "this": []}
                for _ in range(args.rounds):
                    for side, tree in sides.items():
                        runs[side].append(_child(tree, name, args.duration, args.repeats, None))
                best = {side: min(r["cpu_s"] for r in rs) for side, rs in runs.items()}
                sim_s = runs["this"][0]["simulated_s"]
                digests = {r["digest"] for rs in runs.values() for r in rs}
                row = {
                    "controller": name,
                    "simulated_s": sim_s,
                    "base_x_real_time": runs["base"][0]["simulated_s"] / best["base"],
                    "this_x_real_time": sim_s / best["this"],
                    "identical": len(digests) == 1,
                    "status": runs["this"][0]["status"],
                }
                row["speed_ratio"] = row["this_x_real_time"] / row["base_x_real_time"]
                rows.append(row)
        finally:
            if not args.base_tree:
                subprocess.run(
                    ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base_tree)], check=False
                )
    meta: dict[str, Any] = {
        "base": str(args.base_tree) if args.base_tree else args.base,
        "reference": f"ISO 8608 class C, 30 km/h, {args.duration:g} s, seed 1; noise seed 3",
        "rig": "default PlantParams (differential cylinders, imperfections, wheel pans, shared supply, bike)",
        "timing": f"best of {args.rounds} processes x {args.repeats} runs, CPU time, alternating base / this",
    }
    if cold:
        meta["cold_compile_cpu_s"] = cold
    if args.json:
        print(json.dumps({"meta": meta, "results": rows}, indent=2))
        return 0
    print(f"Loop speed (simulated s per CPU s), {meta['reference']}; base = {meta['base']}")
    print(f"{'controller':<14} {'base x':>8} {'this x':>8} {'ratio':>6} {'identical':>9}")
    for r in rows:
        line = (
            f"{r['controller']:<14} {r['base_x_real_time']:>8.0f} {r['this_x_real_time']:>8.0f} "
            f"{r['speed_ratio']:>6.2f} {'yes' if r['identical'] else 'NO':>9}"
        )
        print(line)
    if cold:
        print(
            f"cold compile of the closed-loop kernel (fresh numba cache, CPU s): base {cold['base']:.1f}, "
            f"this {cold['this']:.1f} ({cold['base'] / cold['this']:.1f}x)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
