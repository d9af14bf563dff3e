"""Identification benchmark: how wrong f1, f3 get with the datasheet valve model, and what batch identification fixes.

For each true valve (rows: spool 65 / 80 / 95 Hz, damping 0.55 / 0.85, I/O delay 2 ticks, the
rest as the datasheet: 80 Hz, 0.7, 1 tick), on the mismatched rig (bulk modulus x0.7, valve
gain x1.2, default imperfections and bike) and the ISO 8608 class-C reference at 30 km/h (seed
1, 20 s, the control benchmark's):

  on-line, datasheet : preset "adaptive" (Eq. 16 law, on-line identifier beside it, not feeding
                       it) told the DATASHEET valve model; the identifier's f1, f3 error at the
                       end (the baseline: what the lab gets today)
  batch              : identify_hydraulics on the record of that same run (the identifier does
                       not feed the law, so the record does not depend on it): identified valve
                       frequency, damping, delay and f1, f3 error; the same regression with the
                       datasheet valve for comparison
  on-line, warm      : a second "adaptive" run told the valve model identified by the batch
                       (BacksteppingGains.valve_model_*; estimates still start at 1)

Errors are the worse of the two actuators, in % of the truth (true / design model: sim.design.true_over_design).

    .venv/bin/python benchmarks/identification.py [--json] [--duration-s 20]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from rig_worker.controllers.datasheet import RigDatasheet  # noqa: E402
from rig_worker.controllers.hydraulic_id import identify_hydraulics  # noqa: E402
from rig_worker.controllers.presets import PRESETS  # noqa: E402
from rig_worker.controllers.spec import ControllerSpec, datasheet_valve_model  # noqa: E402
from rig_worker.plant.params import PlantParams  # noqa: E402
from rig_worker.sim.design import true_over_design  # noqa: E402
from rig_worker.sim.road_reference import road_reference  # noqa: E402
from rig_worker.sim.session import SimulationResult, simulate  # noqa: E402
from roadlab_core.signal.tracking import recording_metrics  # noqa: E402
from roadlab_core.wire.run_recording import ACTUATORS  # noqa: E402

DATASHEET = RigDatasheet()  # 80 Hz, zeta 0.7, 1 tick: what the controller and the batch are told
PLANT = PlantParams()  # the simulated rig before the rows change its true valve
FACTORS = (0.7, 1.2)  # bulk modulus, valve gain: true / nominal
ROWS: dict[str, dict[str, Any]] = {
    "valve 65 Hz": {"valve_freq_hz": 65.0},
    "valve 80 Hz (datasheet)": {},
    "valve 95 Hz": {"valve_freq_hz": 95.0},
    "zeta 0.55": {"valve_zeta": 0.55},
    "zeta 0.85": {"valve_zeta": 0.85},
    "delay 2 ticks": {"io_delay_ticks": 2},
}
DATASHEET_VALVE = datasheet_valve_model(DATASHEET)


def _error_pct(estimate: np.ndarray, truth: np.ndarray) -> dict[str, dict[str, float]]:
    """f1, f3 error per actuator [% of the truth]."""
    error = 100.0 * (np.asarray(estimate)[:, [0, 2]] / truth[[0, 2]] - 1.0)
    return {a: {"f1": float(error[i, 0]), "f3": float(error[i, 1])} for i, a in enumerate(ACTUATORS)}


def _worst_pct(estimate: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Largest |error| over the actuators, signed, for f1 and f3 [%]."""
    error = 100.0 * (np.asarray(estimate)[:, [0, 2]] / truth[[0, 2]] - 1.0)
    worst = error[np.argmax(np.abs(error), axis=0), [0, 1]]
    return {"f1": float(worst[0]), "f3": float(worst[1])}


def _online(ref: Any, plant: PlantParams, spec: ControllerSpec) -> tuple[dict[str, Any], SimulationResult]:
    """One run of the on-line identifier: final f1, f3 errors, whether they sit on a projection bound, RMSE."""
    res: SimulationResult = simulate(ref, plant, spec, seed=3)
    out: dict[str, Any] = {"status": res.status, "reason": res.reason}
    if res.status == "completed":
        g = spec.backstepping
        final = res.theta_final
        out["error_pct"] = _error_pct(final, true_over_design(plant, DATASHEET))
        out["at_bound"] = {
            a: bool(np.any(np.isclose(final[i], g.theta_lo) | np.isclose(final[i], g.theta_hi)))
            for i, a in enumerate(ACTUATORS)
        }
        metrics = recording_metrics(res.recording)
        out["rmse_m"] = {a: metrics[a].rmse_m for a in ACTUATORS}
    return out, res


def run_row(ref: Any, valve: dict[str, Any]) -> dict[str, Any]:
    plant = replace(PLANT, **valve).with_factors(*FACTORS)
    truth = true_over_design(plant, DATASHEET)
    row: dict[str, Any] = {"true_valve": {"freq_hz": plant.valve_freq_hz, "zeta": plant.valve_zeta,
                                          "delay_ticks": plant.io_delay_ticks}}  # fmt: skip
    row["online_datasheet"], recorded = _online(ref, plant, PRESETS["adaptive"].with_gains(**DATASHEET_VALVE))
    rec = recorded.recording
    t0 = time.perf_counter()
    ident = identify_hydraulics(rec.x_m, rec.p_a_pa, rec.p_b_pa, rec.u_v, recorded.dt_s, DATASHEET)
    row["batch"] = {
        "wall_s": time.perf_counter() - t0,
        "valve_freq_hz": ident.valve_freq_hz.tolist(),
        "valve_zeta": ident.valve_zeta.tolist(),
        "io_delay_ticks": ident.io_delay_ticks.tolist(),
        "error_pct": _worst_pct(ident.theta, truth),
        "datasheet_error_pct": _worst_pct(ident.nominal_theta, truth),
        "residual_rms_pa_s": ident.residual_rms.tolist(),
        "datasheet_residual_rms_pa_s": ident.nominal_residual_rms.tolist(),
    }
    row["warm_valve_model"] = ident.valve_model()
    row["online_warm"], _ = _online(ref, plant, PRESETS["adaptive"].with_gains(**ident.valve_model()))
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the results as one JSON object")
    parser.add_argument("--duration-s", type=float, default=20.0, help="reference length [s]")
    args = parser.parse_args()
    ref, _ = road_reference("C", 30 / 3.6, args.duration_s, seed=1)
    rows = {name: run_row(ref, valve) for name, valve in ROWS.items()}
    result = {"reference": f"ISO 8608 class C, 30 km/h, seed 1, {args.duration_s:g} s",
              "rig_factors": FACTORS, "rows": rows}  # fmt: skip
    if args.json:
        print(json.dumps(result))
    else:
        _print(result)
    return 0


def _online_cells(entry: dict[str, Any]) -> list[str]:
    """Front, rear 'f1/f3' errors [%], '*' when an estimate sits on its projection bound."""
    if entry["status"] != "completed":
        return [entry["status"]] * 2
    cells = []
    for a in ACTUATORS:
        e = entry["error_pct"][a]
        cells.append(f"{e['f1']:+.1f}/{e['f3']:+.1f}" + ("*" if entry["at_bound"][a] else ""))
    return cells


def _print(result: dict[str, Any]) -> None:
    print(f"reference: {result['reference']}; rig bulk modulus x{FACTORS[0]}, valve gain x{FACTORS[1]}")
    print("errors: f1/f3 in % of the truth (on-line: front, rear; * = an estimate on its projection bound;")
    print("batch: worse actuator); batch valve: front/rear; resid x = datasheet-valve / identified residual")
    header = (f"{'true valve':<24} {'on-line datasheet F':>19} {'R':>9} {'batch Hz':>11} {'zeta':>9} {'delay':>5} "
              f"{'batch f1/f3':>12} {'datasheet-valve batch':>21} {'resid x':>7} {'on-line warm F':>14} {'R':>9} "
              f"{'batch s':>7}")  # fmt: skip
    print(header)
    print("-" * len(header))
    for name, row in result["rows"].items():
        b = row["batch"]
        freq = "/".join(f"{v:.1f}" for v in b["valve_freq_hz"])
        zeta = "/".join(f"{v:.2f}" for v in b["valve_zeta"])
        delay = "/".join(str(v) for v in b["io_delay_ticks"])
        err, ds = b["error_pct"], b["datasheet_error_pct"]
        ratio = max(
            d / r for d, r in zip(b["datasheet_residual_rms_pa_s"], b["residual_rms_pa_s"], strict=True)
        )
        online, warm = _online_cells(row["online_datasheet"]), _online_cells(row["online_warm"])
        print(
            f"{name:<24} {online[0]:>19} {online[1]:>9} {freq:>11} {zeta:>9} {delay:>5} "
            f"{err['f1']:+5.1f}/{err['f3']:+5.1f} {ds['f1']:+10.1f}/{ds['f3']:+6.1f} {ratio:7.2f} "
            f"{warm[0]:>14} {warm[1]:>9} {b['wall_s']:7.2f}"
        )


if __name__ == "__main__":
    raise SystemExit(main())
