"""Control benchmark: every controller on the Belgian-block and an ISO 8608 class-C reference, nominal and mismatched rig.

References (never used for tuning):
  belgian-block : LF wheel acceleration of shared/data/belgian-block-rpc3 (first 20 s, band
                  0.5-25 Hz, K = 72 estimated frequencies), double-integrated analytically,
                  rear = front delayed 100 ms, scaled to 20 mm peak or to the velocity limit
                  (whichever is smaller; the server's RigEnvelope).
  iso8608-C     : class C road at 30 km/h (seed 1), 20 s, band 0.5-25 Hz, rear delayed
                  wheelbase / speed, same scaling.
Rigs: default imperfections and bike; "nominal" (true = nominal parameters) and "mismatched"
(bulk modulus x0.7, valve gain x1.2). Table-3 metrics per controller and actuator, estimates
f1, f3 at the end vs the truth (the identifier's where it is on), the f1, f3 / nominal the law
itself ended with, simulated seconds per wall second; then the integration error
of the fixed-step RK4 against solve_ivp (Radau, rtol 1e-10) on a 0.3 s closed-loop segment.

    .venv/bin/python benchmarks/control.py [--json] [--quick]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from rig_worker.controllers.presets import PRESETS  # noqa: E402
from rig_worker.plant.model import Y_X, integrate_ticks, rhs  # noqa: E402
from rig_worker.plant.params import PlantParams  # noqa: E402
from rig_worker.sim.road_reference import harmonic_reference, road_reference  # noqa: E402
from rig_worker.sim.session import DEFAULT_SUBSTEPS, SimulatedRigSession, simulate  # noqa: E402
from roadlab_core.signal.tracking import recording_metrics  # noqa: E402


def _shared_data() -> Path:
    """../shared/data beside the checkout (or beside a worktree's parent; ROADLAB_SHARED_DATA wins)."""
    import os

    env = os.environ.get("ROADLAB_SHARED_DATA")
    candidates = [Path(env)] if env else []
    candidates += [ROOT.parent / "shared" / "data", ROOT.parent.parent / "shared" / "data"]
    return next((c for c in candidates if c.is_dir()), candidates[0])


BELGIAN = _shared_data() / "belgian-block-rpc3" / "belgian_block_20kph_pass02.rsp"
LF_CHANNEL = "WFT1@LF_Z_Acceler.RN_1"
CONTROLLERS = (
    "pid",
    "pid-dp",
    "backstepping",
    "adaptive",
    "adaptive-identified",
    "adaptive-extended",
    "paper-gains",
)
RIGS = {"nominal": (1.0, 1.0), "mismatched": (0.7, 1.2)}


def belgian_reference(duration_s: float = 20.0) -> tuple[Any, Any]:
    from roadlab_core.signal.harmonic_fit import fit_estimated
    from roadlab_core.signal.preprocess import preprocess
    from server.recordings.readers import read_recording

    rec = read_recording(BELGIAN, BELGIAN.name)
    ch = next(c for c in rec.channels if c.name == LF_CHANNEL)
    pre = preprocess(
        np.asarray(ch.samples, float),
        float(ch.sample_rate_hz),
        band_hz=(0.5, 25.0),
        start_s=0.0,
        end_s=duration_s,
    )
    fit = fit_estimated(pre.time_s, pre.samples, 72, band_hz=(0.5, 25.0))
    ref, usage = harmonic_reference(fit.series, duration_s, 0.1)
    return ref, {"fit_r2": fit.r2, "scale": usage.scale, "limited_by": usage.scale_limited_by,
                 "peak_m": max(usage.excursion_m), "peak_velocity_m_s": max(usage.peak_velocity_m_s)}  # fmt: skip


def iso_reference(duration_s: float = 20.0) -> tuple[Any, Any]:
    ref, usage = road_reference("C", 30 / 3.6, duration_s, seed=1)
    return ref, {"scale": usage.scale, "limited_by": usage.scale_limited_by,
                 "peak_m": max(usage.excursion_m), "peak_velocity_m_s": max(usage.peak_velocity_m_s)}  # fmt: skip


def run_case(ref: Any, rig: str, controller: str) -> dict[str, Any]:
    plant = PlantParams().with_factors(*RIGS[rig])
    spec = PRESETS[controller]
    res = simulate(ref, plant, spec, seed=3)
    row: dict[str, Any] = {"rig": rig, "controller": controller, "status": res.status, "reason": res.reason,
                           "realtime_factor": res.simulated_s / max(res.wall_s, 1e-9), "simulated_s": res.simulated_s}  # fmt: skip
    m = recording_metrics(res.recording)
    for i, a in enumerate(("front", "rear")):
        d = m[a].to_dict()
        if spec.theta_names:
            d["f1_error_pct"] = 100 * (res.theta_final[i, 0] / res.recording.theta_true[i, 0] - 1)
            d["f3_error_pct"] = 100 * (res.theta_final[i, 2] / res.recording.theta_true[i, 2] - 1)
            d["law_f1_f3"] = [float(res.law_theta_final[i, 0]), float(res.law_theta_final[i, 2])]
        row[a] = d
    return row


def integration_error(ref: Any, n_ticks: int = 300, start_tick: int = 5000) -> list[dict[str, float]]:
    """RK4 at several sub-step counts vs Radau on a closed-loop segment (the adaptive run's commands)."""
    plant = PlantParams().with_factors(*RIGS["mismatched"])
    s = SimulatedRigSession(ref, plant, PRESETS["adaptive"], seed=3)
    s.advance(start_tick)
    y0 = s.state_vector
    io0 = s._udelay.copy()  # plant-side I/O state: the valve's input stage and last target
    delay = plant.io_delay_ticks
    pending = s._udelay[:delay].copy()  # the commands already on their way to the valve
    t0 = float(s.t_s[start_tick])  # the null bias drifts with time
    s.advance(n_ticks)
    sent = s.recording(start_tick).u_v
    applied = np.vstack([pending, sent[: n_ticks - delay]])  # the I/O delay's whole ticks
    x_loop = s.x_true()[start_tick:]
    # the integrators are compared on the same ODE: the valve's input stage (threshold, play) and the
    # fractional delay are tick-level maps outside it, so the comparison runs without them
    ideal_io = dataclasses.replace(plant, valve_threshold=0.0, valve_hysteresis=0.0, io_delay_fraction=0.0)
    p = ideal_io.to_array()
    y = y0.copy()
    radau = [y0[[Y_X, 6 + Y_X]]]
    wall0 = time.perf_counter()
    for k in range(n_ticks):
        sol = solve_ivp(
            lambda t, z, u=applied[k], tk=t0 + k * s.dt_s: rhs(z, u, p, tk),
            (0, s.dt_s),
            y,
            method="Radau",
            rtol=1e-10,
            atol=1e-12,
        )
        y = sol.y[:, -1]
        radau.append(y[[Y_X, 6 + Y_X]])
    radau_s = time.perf_counter() - wall0
    radau_x = np.array(radau)[:-1]  # positions at the start of each tick, like x_true
    out = []
    for n_sub in (1, 2, 4, 8):
        xs = integrate_ticks(y0, applied, ideal_io, s.dt_s, n_sub, t0, io0)[:-1][:, [Y_X, 6 + Y_X]]
        err = xs - radau_x
        out.append({"n_sub": n_sub, "step_us": 1e6 * s.dt_s / n_sub, "max_error_m": float(np.max(np.abs(err))),
                    "rms_error_m": float(np.sqrt(np.mean(err**2)))})  # fmt: skip
    # the loop itself used DEFAULT_SUBSTEPS: check the replay reproduces it
    replay = integrate_ticks(y0, applied, plant, s.dt_s, DEFAULT_SUBSTEPS, t0, io0)[:-1][:, [Y_X, 6 + Y_X]]
    assert np.max(np.abs(replay - x_loop)) < 1e-12, "replay does not reproduce the closed loop"
    out.append({"radau_seconds": radau_s})
    return out


def speed(ref: Any, repeats: int = 3) -> dict[str, float]:
    plant = PlantParams().with_factors(*RIGS["mismatched"])
    best = {}
    for name in ("pid", "adaptive"):
        walls = []
        for _ in range(repeats):
            r = simulate(ref, plant, PRESETS[name], seed=3)
            walls.append(r.wall_s)
        best[name] = r.simulated_s / min(walls)
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true", help="5 s references, no integration check (smoke run)")
    args = ap.parse_args()
    dur = 5.0 if args.quick else 20.0
    refs = {"belgian-block": belgian_reference(dur), "iso8608-C-30kmh": iso_reference(dur)}
    rows = []
    for case, (ref, _info) in refs.items():
        for rig in RIGS:
            for ctl in CONTROLLERS:
                row = run_case(ref, rig, ctl)
                row["case"] = case
                rows.append(row)
    summary = []
    for case in refs:
        for rig in RIGS:
            pick = {r["controller"]: r for r in rows if r["case"] == case and r["rig"] == rig}
            for ctl in ("pid-dp", "adaptive", "adaptive-identified", "adaptive-extended", "backstepping"):
                if pick[ctl]["status"] != "completed":
                    summary.append(
                        {"case": case, "rig": rig, "controller": ctl, "improvement_vs_pid_pct": None}
                    )
                    continue
                imp = [
                    100 * (1 - pick[ctl][a]["rmse_m"] / pick["pid"][a]["rmse_m"]) for a in ("front", "rear")
                ]
                summary.append({"case": case, "rig": rig, "controller": ctl, "improvement_vs_pid_pct": imp})
    integ = [] if args.quick else integration_error(refs["iso8608-C-30kmh"][0])
    spd = speed(refs["iso8608-C-30kmh"][0])
    result = {"references": {k: v[1] for k, v in refs.items()}, "rows": rows, "summary": summary,
              "integration": integ, "speed_realtime_factor": spd}  # fmt: skip
    if args.json:
        print(json.dumps(result, default=float))
        return 0
    _print(result)
    return 0


def _print(result: dict[str, Any]) -> None:
    for case, info in result["references"].items():
        print(
            f"reference {case}: "
            + ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in info.items())
        )
    print()
    hdr = f"{'case':<16} {'rig':<10} {'controller':<19} {'act':<5} {'RMSE mm':>8} {'max|e| mm':>9} {'std mm':>7} {'u_rms V':>7} {'rel':>6} {'f1 err%':>8} {'f3 err%':>8} {'law f1,f3':>10} {'x RT':>6}  status"
    print(hdr)
    print("-" * len(hdr))
    for r in result["rows"]:
        for a in ("front", "rear"):
            m = r[a]
            f1 = f"{m['f1_error_pct']:8.1f}" if "f1_error_pct" in m else f"{'-':>8}"
            f3 = f"{m['f3_error_pct']:8.1f}" if "f3_error_pct" in m else f"{'-':>8}"
            law = f"{m['law_f1_f3'][0]:5.2f},{m['law_f1_f3'][1]:4.2f}" if "law_f1_f3" in m else f"{'-':>10}"
            print(f"{r['case']:<16} {r['rig']:<10} {r['controller']:<19} {a:<5} {m['rmse_m'] * 1e3:8.3f} {m['max_error_m'] * 1e3:9.3f} "
                  f"{m['std_error_m'] * 1e3:7.3f} {m['u_rms_v']:7.3f} {m['relative_rmse']:6.3f} {f1} {f3} {law:>10} {r['realtime_factor']:6.0f}  "
                  f"{r['status']}" + (f" ({r['reason'][:60]})" if r["reason"] else ""))  # fmt: skip
    print()
    print("RMSE improvement over PID + FF [%] (front, rear):")
    for s in result["summary"]:
        imp = s["improvement_vs_pid_pct"]
        txt = "failed" if imp is None else f"{imp[0]:+.1f}, {imp[1]:+.1f}"
        print(f"  {s['case']:<16} {s['rig']:<10} {s['controller']:<19} {txt}")
    if result["integration"]:
        print()
        print("integration error vs solve_ivp Radau (rtol 1e-10), 0.3 s closed-loop segment, positions:")
        for r in result["integration"]:
            if "n_sub" in r:
                print(
                    f"  RK4 n_sub={r['n_sub']} (h = {r['step_us']:.0f} us): max {r['max_error_m'] * 1e6:.4f} um, rms {r['rms_error_m'] * 1e6:.4f} um"
                )
    print()
    print(
        "simulated seconds per wall second (best of 3, 20 s mismatched iso case): "
        + ", ".join(f"{k} {v:.0f}x" for k, v in result["speed_realtime_factor"].items())
    )


if __name__ == "__main__":
    raise SystemExit(main())
