"""Tune every controller preset by the same method and budget; print the tuned gains (table, or --json).

Method (identical for each controller): scipy.optimize.differential_evolution over the
listed gains (log scale where a gain spans decades), population sized so that every
controller gets about the same number of closed-loop evaluations (BUDGET), seed 0, no
polishing. Objective: mean relative RMSE (front and rear) over the TRAINING references,
ISO 8608 class B at 50 km/h (seed 101) and class D at 30 km/h (seed 202), 10 s each, scaled
like the benchmark (20 mm peak or the velocity limit), each on three TRAINING rigs (default
imperfections, bike on): the nominal rig (true = nominal, as commissioned) and two mismatched
ones spanning the design uncertainty of the valve gain (+/-20 %, issue 4), both with a warm-oil
bulk modulus x0.85: (x0.85, x0.8) and (x0.85, x1.2). Not the benchmark's references; its
rig (x0.7, x1.2) is not among them. A run that trips scores 10 + (fraction of the run not done). The benchmark's
references (Belgian block, class C at 30 km/h) and its mismatch are never used here.

    .venv/bin/python benchmarks/tune_controllers.py [--budget 300] [--only adaptive,...] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import differential_evolution

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from rig_worker.controllers.presets import ADAPTIVE, ADAPTIVE_EXTENDED, BACKSTEPPING, PID  # noqa: E402
from rig_worker.controllers.spec import ControllerSpec  # noqa: E402
from rig_worker.plant.params import PlantParams  # noqa: E402
from rig_worker.sim.road_reference import road_reference  # noqa: E402
from rig_worker.sim.session import simulate  # noqa: E402
from server.signal.tracking import recording_metrics  # noqa: E402

TRAINING = (("B", 50 / 3.6, 101), ("D", 30 / 3.6, 202))
TRAINING_S = 10.0
TRAINING_RIGS = ((1.0, 1.0), (0.85, 0.8), (0.85, 1.2))  # (bulk modulus factor, valve gain factor)
BUDGET = 600  # closed-loop evaluations per controller (each = 2 references x 3 rigs)


@dataclass(frozen=True)
class Dim:
    name: str  # a gain of PidGains / BacksteppingGains; "gamma1"/"gamma3" set gamma[0]/gamma[2]
    lo: float
    hi: float
    log: bool = True


_BS_CORE = (
    Dim("k1_per_s", 10.0, 3000.0),
    Dim("k2_per_s", 10.0, 3000.0),
    Dim("k3_per_s", 10.0, 3000.0),
    Dim("observer_hz", 10.0, 150.0),
    Dim("mass_factor", 0.3, 4.0),
    Dim("valve_tau_s", 0.0, 6e-3, log=False),
)
_GAMMAS = (Dim("gamma1", 1e-4, 10.0), Dim("gamma3", 1e-4, 10.0))

SPACES: dict[str, tuple[ControllerSpec, tuple[Dim, ...]]] = {
    "pid": (
        PID,
        (
            Dim("kp_v_m", 300.0, 30000.0),
            Dim("ki_v_m_s", 1.0, 3e5),
            Dim("kd_v_s_m", 0.01, 30.0),
            Dim("kff_v_s_m", 8.0, 25.0, log=False),
            Dim("derivative_cutoff_hz", 20.0, 400.0),
        ),
    ),
    "backstepping": (BACKSTEPPING, _BS_CORE),
    "adaptive": (ADAPTIVE, _BS_CORE + _GAMMAS),
    "adaptive-extended": (ADAPTIVE_EXTENDED, _BS_CORE + (Dim("command_filter_hz", 20.0, 150.0),) + _GAMMAS),
}


def apply(spec: ControllerSpec, dims: tuple[Dim, ...], z: np.ndarray) -> ControllerSpec:
    """The spec with the gains decoded from the optimiser's vector z (log10 where Dim.log)."""
    values = {d.name: (10.0**v if d.log else float(v)) for d, v in zip(dims, z, strict=True)}
    if spec.kind == "pid":
        return replace(spec, pid=replace(spec.pid, **values))
    gamma = list(spec.backstepping.gamma)
    for j, key in ((0, "gamma1"), (2, "gamma3")):
        if key in values:
            gamma[j] = values.pop(key)
    return replace(spec, backstepping=replace(spec.backstepping, gamma=tuple(gamma), **values))


def training_references() -> list[Any]:
    return [road_reference(c, v, TRAINING_S, seed)[0] for c, v, seed in TRAINING]


def score(spec: ControllerSpec, refs: list[Any], plant: PlantParams) -> float:
    total = 0.0
    cases = [(ref, plant.with_factors(*f)) for ref in refs for f in TRAINING_RIGS]
    for ref, rig in cases:
        res = simulate(ref, rig, spec, seed=7)
        if res.status != "completed":
            total += 10.0 + 1.0 - res.ticks_done / res.ticks_planned
            continue
        m = recording_metrics(res.recording)
        total += 0.5 * (m["front"].relative_rmse + m["rear"].relative_rmse)
    return total / len(cases)


def tune(name: str, budget: int, refs: list[Any], plant: PlantParams) -> dict[str, Any]:
    spec, dims = SPACES[name]
    bounds = [(math.log10(d.lo), math.log10(d.hi)) if d.log else (d.lo, d.hi) for d in dims]
    popsize = max(2, round(math.sqrt(budget) / len(dims)))
    maxiter = max(1, round(budget / (popsize * len(dims))) - 1)
    evals = 0

    def objective(z: np.ndarray) -> float:
        nonlocal evals
        evals += 1
        return score(apply(spec, dims, z), refs, plant)

    t0 = time.perf_counter()
    res = differential_evolution(
        objective, bounds, popsize=popsize, maxiter=maxiter, seed=0, polish=False, tol=0
    )
    tuned = apply(spec, dims, res.x)
    gains = tuned.to_dict()["gains"]
    return {
        "controller": name,
        "objective": float(res.fun),
        "evaluations": evals,
        "seconds": time.perf_counter() - t0,
        "gains": {
            d.name: (
                gains["gamma"][0 if d.name == "gamma1" else 2]
                if d.name.startswith("gamma")
                else gains[d.name]
            )
            for d in dims
        },
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=BUDGET)
    ap.add_argument("--only", default=",".join(SPACES))
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    plant = PlantParams()
    refs = training_references()
    results = [tune(n, args.budget, refs, plant) for n in args.only.split(",")]
    if args.json:
        print(json.dumps(results))
        return 0
    print(f"{'controller':<20} {'objective':>9} {'evals':>6} {'s':>6}  gains")
    for r in results:
        g = ", ".join(f"{k}={v:.3g}" for k, v in r["gains"].items())
        print(f"{r['controller']:<20} {r['objective']:>9.4f} {r['evaluations']:>6} {r['seconds']:>6.0f}  {g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
