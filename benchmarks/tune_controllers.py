"""Tune every controller preset by the same robust method and budget; print the tuned gains (table, or --json).

Method (identical for each controller): scipy.optimize.differential_evolution over the
listed gains (log scale where a gain spans decades), population sized so that every
controller gets about the same number of closed-loop evaluations (BUDGET), seed 0, no
polishing.

Robust objective (identical for each controller; a lab tunes with margin): every TRAINING
reference, ISO 8608 class B at 50 km/h (seed 101) and class D at 30 km/h (seed 202), 5 s each,
scaled like the benchmark (20 mm peak or the velocity limit), runs on every TRAINING rig, a
3 x 2 grid of true-vs-nominal factors, bulk modulus {x0.6, x0.8, x1.0} x valve gain {x0.8,
x1.25} (default imperfections, bike on). The grid spans the region bulk x0.6..x1.0, valve
x0.8..x1.25 (warm, aerated oil; the valve gain's design uncertainty); the benchmark's rig
(x0.7, x1.2) lies inside it but is not one of its points. Per case the cost is

    c = relative RMSE (mean of front and rear)
        + U_WEIGHT * max over actuators of max(0, u_rms / u_ff - U_RATIO)

where u_ff = rms(v_ref) (-f1) / (f3 sqrt(P_s)) is the command a perfect velocity feed-forward
would need on that (true) rig: a loop whose command is U_RATIO times that is limit-cycling or
fighting noise, not tracking. A run that trips (supervisor) or goes unstable costs
10 + (fraction of the run not done). The objective is the mean plus the worst case:
J = (mean_cases(c) + max_cases(c)) / 2. The benchmark's references (Belgian block, class C at
30 km/h) are never used here.

    .venv/bin/python benchmarks/tune_controllers.py [--budget 1800] [--only adaptive,...] [--json]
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

from rig_worker.controllers.presets import (  # noqa: E402
    ADAPTIVE,
    ADAPTIVE_EXTENDED,
    ADAPTIVE_IDENTIFIED,
    BACKSTEPPING,
    PID,
)
from rig_worker.controllers.spec import ControllerSpec  # noqa: E402
from rig_worker.plant.params import PlantParams  # noqa: E402
from rig_worker.sim.road_reference import road_reference  # noqa: E402
from rig_worker.sim.session import simulate  # noqa: E402
from server.signal.tracking import recording_metrics  # noqa: E402

TRAINING = (("B", 50 / 3.6, 101), ("D", 30 / 3.6, 202))
TRAINING_S = 5.0
# (bulk modulus factor, valve gain factor): a grid over the region, not the benchmark's point
TRAINING_RIGS = tuple((b, g) for b in (0.6, 0.8, 1.0) for g in (0.8, 1.25))
BUDGET = 1800  # closed-loop evaluations per controller (each = 2 references x 6 rigs; 4-5 min on one core)
U_RATIO = 1.5  # u_rms above this multiple of the feed-forward command is penalised
U_WEIGHT = 0.1  # cost per unit of excess u_rms ratio (relative RMSE units)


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
    "adaptive-identified": (ADAPTIVE_IDENTIFIED, _BS_CORE + _GAMMAS),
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


def feedforward_u_rms(ref: Any, rig: PlantParams) -> np.ndarray:
    """(2,) rms command [V] of a perfect velocity feed-forward on `rig`: rms(v_ref) (-f1) / (f3 sqrt(P_s))."""
    f1, _, f3 = rig.hydraulic_coefficients()
    v_rms = np.sqrt(np.mean(np.asarray(ref.v_m_s) ** 2, axis=0))
    return v_rms * (-f1) / (f3 * math.sqrt(rig.supply_pressure_pa))


def case_cost(spec: ControllerSpec, ref: Any, rig: PlantParams) -> float:
    """Relative RMSE + u_rms excess penalty of one closed-loop run; 10 + unfinished fraction if it trips."""
    res = simulate(ref, rig, spec, seed=7)
    if res.status != "completed":
        return 10.0 + 1.0 - res.ticks_done / res.ticks_planned
    m = recording_metrics(res.recording)
    u_ff = feedforward_u_rms(ref, rig)
    excess = max(max(0.0, m[a].u_rms_v / u_ff[i] - U_RATIO) for i, a in enumerate(("front", "rear")))
    return 0.5 * (m["front"].relative_rmse + m["rear"].relative_rmse) + U_WEIGHT * excess


def score(spec: ControllerSpec, refs: list[Any], plant: PlantParams) -> float:
    """Robust objective: (mean + max) / 2 of the case costs over references x TRAINING_RIGS."""
    costs = [case_cost(spec, ref, plant.with_factors(*f)) for ref in refs for f in TRAINING_RIGS]
    c = [x if math.isfinite(x) else 20.0 for x in costs]
    return 0.5 * (float(np.mean(c)) + max(c))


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
