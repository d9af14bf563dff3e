"""Tune every controller preset by the same Monte-Carlo protocol, optimiser and budget; print the tuned gains.

Protocol (identical for each controller, issue 10):
- Training rigs: `mc_rigs.training_rigs(N_RIGS)`, 50 random rigs drawn from the documented ranges
  of `mc_rigs.RANGES` (oil, valve gain and dynamics, 1-2 ticks of delay, friction, valve null bias,
  volumes, masses, tyres, and the plant's further imperfections where it has them), seeds from
  TRAINING_SEED. Rig k runs training road k mod 4 (`mc_rigs.TRAINING_ROADS`: ISO 8608 B/50,
  D/30, C/40, E/20 km/h, own seeds) for TRAINING_S = 30 s. The held-out rigs and roads of
  benchmarks/robustness.py (HELDOUT_SEED, HELDOUT_ROADS) and the ../shared/data files are never
  used here (`mc_rigs.assert_disjoint`).
- Stability requirement: before the training runs, a candidate runs 8 s on each stress rig (the
  nominal rig with valve gain x1.5 and one extra tick of delay, `mc_rigs.stress_rig`, with its
  wheel-pan mode at the default 60 Hz and at the ends of the documented range, 30 and 100 Hz:
  STRESS_MODES_HZ; and the two slow corners of the documented ranges, `mc_rigs.corner_rigs`:
  valve 50 Hz / zeta 0.5 / gain x1.25, 2.99 ticks, on soft and on stiff hydraulics, each on the
  road and on a 1-30 Hz sine sweep); if one does not complete (limit cycle, trip, divergence) it scores STRESS_FAIL
  and the training runs are skipped. The margin is a constraint, not a cost: gains are chosen
  for it first, for RMSE second.
- Response requirement (a constraint of the same kind, after the stress runs): the closed-loop
  amplitude ratio |x / x_ref| over 0.5-40 Hz from a short small-signal multisine
  (`freq_response`, RESPONSE_SWEEP: 4 s window, its own phases) stays <= +3 dB (1.41) on the
  nominal rig (the x1.5 + one tick stress rigs' peaks are reported, not bounded);
  a candidate above the bound scores RESPONSE_FAIL + the summed excess (graded, so the search
  can walk out of it) and the training runs are skipped. Why those bounds: RESPONSE_PEAK_*.
- Per case cost: relative RMSE (mean of front and rear) + U_WEIGHT x max(0, u_rms / u_ff -
  U_RATIO) (u_ff: the command a perfect velocity feed-forward needs on that true rig); a run
  that trips or goes unstable costs 10 + the fraction not done. Objective: (mean + max) / 2 over
  the 50 cases.
- Optimiser (the same for every controller): a bounded Nelder-Mead over the listed gains (log10
  where a gain spans decades) started from the current preset (x0), first simplex steps
  LOCAL_STEP of each range, at most --budget objective evaluations (`--method de`: scipy
  differential_evolution, seed 0, no polishing, population and generations sized to the budget).
  The result says which gains ended within 2 % (of the log range) of a search bound: the bounds
  must not end on the optimum.

Cost: one evaluation is 50 x 30 s = 1500 simulated seconds, 20-27 s of wall time for the fixed laws
and 41 s for adaptive on the shared 2-core machine at load 8-12 (2026-12-18; a candidate that fails a
stress run or the response bound costs 1-2 s); measure with --measure.

    nice -n 10 .venv/bin/python benchmarks/tune_controllers.py [--budget 60] [--only pid,pid-dp,...] [--json]
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import differential_evolution, minimize

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks import freq_response, mc_rigs  # noqa: E402
from rig_worker.controllers.presets import (  # noqa: E402
    ADAPTIVE,
    ADAPTIVE_EXTENDED,
    ADAPTIVE_IDENTIFIED,
    BACKSTEPPING,
    PID,
    PID_DP,
)
from rig_worker.controllers.spec import ControllerSpec  # noqa: E402
from rig_worker.plant.params import PlantParams  # noqa: E402
from rig_worker.sim.session import simulate  # noqa: E402
from roadlab_core.signal.tracking import recording_metrics  # noqa: E402

N_RIGS = 50
TRAINING_S = 30.0
STRESS_S = 8.0
STRESS_FAIL = 20.0
BUDGET = 60  # objective evaluations per controller (each 50 x 30 s runs + the stress run)
LOCAL_STEP = 0.05  # first simplex step of the local search, share of each gain's (log) search range
U_RATIO = 1.5  # u_rms above this multiple of the feed-forward command is penalised
U_WEIGHT = 0.1  # cost per unit of excess u_rms ratio (relative RMSE units)


@dataclass(frozen=True)
class Dim:
    name: str  # a gain of PidGains / BacksteppingGains; "gamma1"/"gamma3" set gamma[0]/gamma[2]
    lo: float
    hi: float
    log: bool = True


_BIAS = (Dim("bias_gamma", 0.1, 1000.0),)
_BS_CORE = (
    Dim("k1_per_s", 10.0, 3000.0),
    Dim("k2_per_s", 10.0, 3000.0),
    Dim("k3_per_s", 10.0, 3000.0),
    Dim("observer_hz", 10.0, 150.0),
    Dim("mass_factor", 0.3, 10.0),
    Dim("valve_tau_s", 0.0, 6e-3, log=False),
)
_GAMMAS = (Dim("gamma1", 1e-4, 10.0), Dim("gamma3", 1e-4, 10.0))
# robustness on untuned rigs: the pressure feedback filter (the wheel-pan mode) and the valve-lag
# command filter; for the adaptive law the lower projection bound of theta_3 (a low f3 estimate is a
# high loop gain) and the sigma leakage
_FILTERS = (Dim("pressure_filter_hz", 10.0, 300.0), Dim("command_filter_hz", 15.0, 200.0))
_ROBUST_ADAPT = (Dim("theta3_lo", 0.3, 0.95, log=False), Dim("theta_sigma_per_s", 1e-3, 10.0))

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
    "pid-dp": (
        PID_DP,
        (
            Dim("kp_v_m", 300.0, 30000.0),
            Dim("ki_v_m_s", 1.0, 3e5),
            Dim("kd_v_s_m", 0.01, 30.0),
            Dim("kff_v_s_m", 8.0, 25.0, log=False),
            Dim("derivative_cutoff_hz", 20.0, 400.0),
            Dim("kaff_v_s2_m", -0.4, 0.4, log=False),  # was +/-0.05, then +/-0.1: ended on both
            Dim("kdp_v_pa", 1e-9, 1e-5),
            Dim("dp_highpass_hz", 0.1, 20.0),
        ),
    ),
    "backstepping": (BACKSTEPPING, _BS_CORE + _BIAS + _FILTERS),
    "adaptive": (ADAPTIVE, _BS_CORE + _GAMMAS + _BIAS + _FILTERS + _ROBUST_ADAPT),
    "adaptive-identified": (ADAPTIVE_IDENTIFIED, _BS_CORE + _GAMMAS + _BIAS),
    "adaptive-extended": (
        ADAPTIVE_EXTENDED,
        _BS_CORE + (Dim("command_filter_hz", 20.0, 150.0),) + _GAMMAS + _BIAS,
    ),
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
    lo = list(spec.backstepping.theta_lo)
    if "theta3_lo" in values:
        lo[2] = values.pop("theta3_lo")
    return replace(
        spec, backstepping=replace(spec.backstepping, gamma=tuple(gamma), theta_lo=tuple(lo), **values)
    )


def training_set(n_rigs: int = N_RIGS, duration_s: float = TRAINING_S) -> list[tuple[Any, PlantParams]]:
    """(reference, rig) per training case: rig k on training road k mod 4."""
    mc_rigs.assert_disjoint()
    refs = [mc_rigs.road(r, duration_s) for r in mc_rigs.TRAINING_ROADS]
    return [(refs[k % len(refs)], rig) for k, rig in enumerate(mc_rigs.training_rigs(n_rigs))]


# Response requirement (a constraint like the stability one): closed-loop |x / x_ref| over 0.5-40 Hz on
# the nominal rig from a short small-signal multisine (4 s window of whole periods, 0.25 Hz resolution,
# its own phases: not the benchmark's 8 s one; the peak agrees with it within 3 %) stays <= +3 dB:
# the flatness band in which a rig's bandwidth is specified (response within +/-3 dB) and the
# classical resonance-peak limit M_r <= 1.4 of a well-damped servo (phase margin ~45 deg). The stress
# rigs (x1.5 valve gain + one tick) are measured and reported, not bounded: there the velocity
# feed-forward alone gives 1.5, every preset peaks 3.2-3.5 at 40 Hz, and +6 dB needed pid-dp
# detuned to Kp 700 V/m, Kff 16 V s/m (probed 2026-12-18); their requirement stays completion.
RESPONSE_REQUIRED = True
RESPONSE_SWEEP = freq_response.Sweep(window_s=4.0, start_s=1.0, n_lines=20, seed=6)
RESPONSE_PEAK_NOMINAL = 10 ** (3 / 20)  # 1.41
RESPONSE_FAIL = 12.0  # + the excess: worse than any stable, flat candidate, better than an unstable one

STRESS_SWEEP_HZ = (1.0, 30.0)  # log sweep of the corner stress runs
STRESS_MODES_HZ = (None, 30.0, 100.0)  # wheel-pan mode of the stress rigs (None: the default rig's)


def stress_cases() -> list[tuple[Any, PlantParams]]:
    """(reference, rig) of the stability requirement: valve gain x1.5 + one tick on the nominal rig, with
    its structural mode at the default and at the ends of its documented range; and the slow corner
    of the documented ranges on soft and on stiff hydraulics (`mc_rigs.corner_rigs`)."""
    ref = mc_rigs.road(mc_rigs.TRAINING_ROADS[1], STRESS_S)
    rig = mc_rigs.stress_rig(mc_rigs.DIFFERENTIAL)
    cases = [(ref, rig if f is None else replace(rig, structural_mode_hz=f)) for f in STRESS_MODES_HZ]
    # the corners also on a sine sweep (a training one: the held-out sweeps are 0.5-25 and 5-40 Hz): on
    # the road alone the tuner ended on the edge of a 30 Hz limit cycle the sweep finds
    sweep = mc_rigs.sweep_reference(*STRESS_SWEEP_HZ, STRESS_S)
    return cases + [(r, corner) for corner in mc_rigs.corner_rigs().values() for r in (ref, sweep)]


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


def response_rigs() -> dict[str, tuple[PlantParams, float | None]]:
    """(rig, bound on |x / x_ref| or None: reported only) of the response requirement: the nominal rig
    at +3 dB; the x1.5 + one tick stress rig (pan mode 60, 30, 100 Hz) reported."""
    rig = mc_rigs.stress_rig(mc_rigs.DIFFERENTIAL)
    out: dict[str, tuple[PlantParams, float | None]] = {
        "nominal": (mc_rigs.DIFFERENTIAL, RESPONSE_PEAK_NOMINAL)
    }
    for f in STRESS_MODES_HZ:
        out[f"stress-{f or rig.structural_mode_hz:g}Hz"] = (
            rig if f is None else replace(rig, structural_mode_hz=f),
            None,
        )
    return out


def response_excess(spec: ControllerSpec) -> tuple[float, float]:
    """(unfinished fraction of the sweep runs, sum of the peaks' excess over their bounds) of the response
    requirement: RESPONSE_SWEEP on each of `response_rigs()`."""
    missed = excess = 0.0
    for rig, bound in response_rigs().values():
        if bound is None:
            continue
        status, h = freq_response.measure(spec, rig, RESPONSE_SWEEP, _response_ref(), seed=7)
        if h is None:
            missed += 1.0
        else:
            excess += max(0.0, freq_response.peak_ratio(h) - bound)
    return missed, excess


def response_peaks(spec: ControllerSpec) -> str:
    """The response requirement's peaks, one 'rig peak/bound' per rig (for --measure and the report)."""
    cells = []
    for name, (rig, bound) in response_rigs().items():
        status, h = freq_response.measure(spec, rig, RESPONSE_SWEEP, _response_ref(), seed=7)
        peak = status if h is None else f"{freq_response.peak_ratio(h):.2f}"
        cells.append(f"{name} {peak}" + ("" if bound is None else f" (<= {bound:.2f})"))
    return ", ".join(cells)


@functools.cache
def _response_ref() -> Any:
    return freq_response.multisine(RESPONSE_SWEEP)  # built once per process


def score(
    spec: ControllerSpec, cases: list[tuple[Any, PlantParams]], stress: list[tuple[Any, PlantParams]]
) -> float:
    """Robust objective: STRESS_FAIL (+ the unfinished fractions) if a stress rig or a response sweep does
    not complete, RESPONSE_FAIL + the excess if a response peak is above its bound, else (mean + max) / 2
    of the case costs."""
    missed = 0.0
    for ref, rig in stress:
        res = simulate(ref, rig, spec, seed=7)
        if res.status != "completed":
            missed += 1.0 - res.ticks_done / res.ticks_planned
    if missed > 0.0:
        return STRESS_FAIL + missed
    if RESPONSE_REQUIRED:
        missed, excess = response_excess(spec)
        if missed > 0.0:
            return STRESS_FAIL + missed
        if excess > 0.0:
            return RESPONSE_FAIL + excess
    costs = [case_cost(spec, ref, rig) for ref, rig in cases]
    c = [x if math.isfinite(x) else 20.0 for x in costs]
    return 0.5 * (float(np.mean(c)) + max(c))


def tune(
    name: str,
    budget: int,
    cases: list[tuple[Any, PlantParams]],
    stress: list[tuple[Any, PlantParams]],
    start: dict[str, Any] | None = None,
    method: str = "local",
) -> dict[str, Any]:
    spec, dims = SPACES[name]
    if start:  # another starting point x0 (e.g. a hand-found stable one, or another preset's gains)
        spec = _with_start(spec, start)
    bounds = [(math.log10(d.lo), math.log10(d.hi)) if d.log else (d.lo, d.hi) for d in dims]
    popsize = max(2, round(math.sqrt(budget) / len(dims)))
    maxiter = max(1, round(budget / (popsize * len(dims))) - 1)
    evals = 0

    def objective(z: np.ndarray) -> float:
        nonlocal evals
        evals += 1
        return score(apply(spec, dims, z), cases, stress)

    x0 = np.array([_encode(spec, d) for d in dims])
    x0 = np.clip(x0, [b[0] for b in bounds], [b[1] for b in bounds])
    t0 = time.perf_counter()
    start_objective = objective(x0)
    if method == "de":
        res = differential_evolution(
            objective, bounds, popsize=popsize, maxiter=maxiter, seed=0, polish=False, tol=0, x0=x0
        )
    else:
        # bounded Nelder-Mead from x0, first simplex steps LOCAL_STEP of each range towards the interior
        lo_b, hi_b = np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])
        step = LOCAL_STEP * (hi_b - lo_b) * np.where(x0 + LOCAL_STEP * (hi_b - lo_b) <= hi_b, 1.0, -1.0)
        simplex = np.vstack([x0, x0 + np.diag(step)])
        res = minimize(
            objective, x0, method="Nelder-Mead", bounds=bounds,
            options={"initial_simplex": simplex, "maxfev": budget - 1, "xatol": 1e-6, "fatol": 1e-6},
        )  # fmt: skip
    tuned = apply(spec, dims, res.x)
    span = np.array([b[1] - b[0] for b in bounds])
    at_bound = [d.name for d, z, b, w in zip(dims, res.x, bounds, span, strict=True)
                if min(z - b[0], b[1] - z) < 0.02 * w]  # fmt: skip
    gains = tuned.to_dict()["gains"]
    return {
        "controller": name,
        "objective": float(res.fun),
        "start_objective": float(start_objective),
        "evaluations": evals,
        "at_bound": at_bound,
        "seconds": time.perf_counter() - t0,
        "method": method,
        "gains": {d.name: _gain(gains, d.name) for d in dims},
        "response_peaks": response_peaks(tuned),
    }


def _with_start(spec: ControllerSpec, start: dict[str, Any]) -> ControllerSpec:
    changes = dict(start)
    gamma = list(spec.backstepping.gamma)
    for j, key in ((0, "gamma1"), (2, "gamma3")):
        if key in changes:
            gamma[j] = float(changes.pop(key))
    if spec.kind == "backstepping":
        changes["gamma"] = tuple(gamma)
        if "theta3_lo" in changes:
            lo = list(spec.backstepping.theta_lo)
            lo[2] = float(changes.pop("theta3_lo"))
            changes["theta_lo"] = tuple(lo)
    changes = {k: tuple(v) if isinstance(v, list) else v for k, v in changes.items()}
    return spec.with_gains(**changes)


def _gain(gains: dict[str, Any], name: str) -> float:
    if name in ("gamma1", "gamma3"):
        return float(gains["gamma"][0 if name == "gamma1" else 2])
    if name == "theta3_lo":
        return float(gains["theta_lo"][2])
    return float(gains[name])


def _encode(spec: ControllerSpec, d: Dim) -> float:
    v = _gain(spec.to_dict()["gains"], d.name)
    if d.log:
        return math.log10(max(float(v), d.lo))
    return float(v)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=BUDGET)
    ap.add_argument("--only", default="pid,pid-dp,backstepping,adaptive")
    ap.add_argument("--rigs", type=int, default=N_RIGS)
    ap.add_argument("--method", choices=("local", "de"), default="local",
                    help="local: bounded Nelder-Mead from the preset (default); de: differential evolution")  # fmt: skip
    ap.add_argument("--duration", type=float, default=TRAINING_S, help="seconds per training run")
    ap.add_argument("--measure", action="store_true", help="time one evaluation of each preset and stop")
    ap.add_argument("--start", type=json.loads, default=None,
                    help='JSON gains replacing the preset\'s as the starting point, e.g. \'{"k2_per_s": 100}\' '
                         "(one controller with --only)")  # fmt: skip
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    cases = training_set(args.rigs, args.duration)
    stress = stress_cases()
    if args.measure:
        for n in args.only.split(","):
            spec = _with_start(SPACES[n][0], args.start or {})
            t0 = time.perf_counter()
            j = score(spec, cases, stress)
            print(f"{n:<20} objective {j:.4f}  one evaluation {time.perf_counter() - t0:.1f} s")
            print(f"{'':<20} response peaks: {response_peaks(spec)}")
        return 0
    results = []
    for n in args.only.split(","):
        results.append(tune(n, args.budget, cases, stress, args.start, args.method))
        print(json.dumps(results[-1]), file=sys.stderr, flush=True)  # progress, one line per controller
    if args.json:
        print(json.dumps(results))
        return 0
    print(f"{'controller':<20} {'start':>8} {'objective':>9} {'evals':>6} {'s':>6}  gains (at a bound)")
    for r in results:
        g = ", ".join(f"{k}={v:.3g}" for k, v in r["gains"].items())
        print(f"{r['controller']:<20} {r['start_objective']:>8.4f} {r['objective']:>9.4f} {r['evaluations']:>6} "
              f"{r['seconds']:>6.0f}  {g} ({', '.join(r['at_bound']) or 'none'})")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
