"""`roadlab simulate`: one closed-loop run of a displacement reference on the simulated rig, metrics as JSON.

The CSV (t [s], x_front [m], x_rear [m], zero-mean displacement from anywhere) goes through
the same path as a stored reference: smooth differentiable fit, rig-safety shaping (placed at
mid-stroke, faded in and out, stroke/velocity/acceleration checks; refused with the reason if
it cannot be made safe), sampling at the loop rate; then `rig_worker.sim.simulate`, the code
the worker runs for simulated rigs.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from roadlab_core.cli import CliError
from roadlab_core.loop_rate import LOOP_RATE_HZ

CONTROLLER_CHOICES = (
    "adaptive",
    "adaptive-identified",
    "backstepping",
    "pid",
    "pid-dp",
    "adaptive-extended",
    "paper-gains",
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--reference", required=True, type=Path, help="CSV with columns t [s], x_front [m], x_rear [m]"
    )
    # the default (= rig_worker.controllers.presets.DEFAULT, held by a test; not imported: --help stays
    # light) is the best preset on held-out rigs among those stable with the margin (docs/simulation.md)
    parser.add_argument("--controller", default="backstepping", choices=CONTROLLER_CHOICES)
    parser.add_argument(
        "--bulk-modulus-factor", type=float, default=1.0, help="true / nominal oil bulk modulus"
    )
    parser.add_argument("--valve-gain-factor", type=float, default=1.0, help="true / nominal valve flow gain")
    parser.add_argument(
        "--valve-freq-hz", type=float, default=None, help="true spool natural frequency [Hz] (datasheet 80)"
    )
    parser.add_argument(
        "--valve-zeta", type=float, default=None, help="true spool damping ratio (datasheet 0.7)"
    )
    parser.add_argument(
        "--io-delay-ticks", type=int, default=None, help="true I/O delay in loop ticks (datasheet 1)"
    )
    parser.add_argument(
        "--plant",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="set a parameter of the TRUE simulated rig (repeatable); the keys, ranges and messages of a "
        "sim rig's `plant` in the API (roadlab_core/rig_description.py, docs/simulation.md)",
    )
    parser.add_argument(
        "--identify",
        action="store_true",
        help="identify valve dynamics, delay and f1, f2, f3 from the run's record (batch, hydraulic_id)",
    )
    parser.add_argument("--seed", type=int, default=0, help="sensor-noise seed")
    parser.add_argument(
        "--no-imperfections", action="store_true", help="ideal sensors, no friction, no quantisation"
    )
    parser.add_argument("--no-bike", action="store_true", help="actuators without the motorcycle on them")
    parser.add_argument("--substeps", type=int, default=None, help="RK4 sub-steps per loop tick (default 4)")
    parser.add_argument("--rate-hz", type=float, default=LOOP_RATE_HZ, help="loop rate [Hz]")
    parser.add_argument("--fade-s", type=float, default=None, help="fade-in/out duration [s] (default 1)")
    parser.add_argument(
        "--scale-to-fit", action="store_true", help="scale down to the rig's limits instead of refusing"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _build_reference(args: argparse.Namespace, plant: dict[str, Any]) -> Any:
    """The reference shaped to the envelope of THIS plant: the one the server gives a sim rig with it."""
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from roadlab_core.signal.envelope import envelope_for_plant
    from roadlab_core.signal.reference import ShapingOptions, reference_from_table
    from roadlab_core.signal.sampled_displacement import read_displacement_csv

    path: Path = args.reference
    if not path.is_file():
        raise CliError(f"reference file not found: {path}")
    table = read_displacement_csv(path.read_bytes())
    options: dict[str, Any] = {}
    if args.fade_s is not None:
        options["fade_s"] = args.fade_s
    if args.scale_to_fit:
        options.update(scale_to_fit=True, scale_to_velocity=True, scale_to_acceleration=True)
    try:
        envelope = envelope_for_plant(plant)
    except ValueError as exc:
        raise CliError(f"--plant: {exc}") from None
    shaped = reference_from_table(table, envelope, ShapingOptions(**options))
    return shaped.sample(args.rate_hz), envelope


def run(args: argparse.Namespace) -> int:
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from rig_worker.controllers.presets import preset
    from rig_worker.plant.params import PlantParams
    from rig_worker.sim.design import datasheet_for
    from rig_worker.sim.session import DEFAULT_SUBSTEPS, simulate
    from roadlab_core.rig_description import DATASHEET_VALUES

    for name in ("bulk_modulus_factor", "valve_gain_factor"):
        value = getattr(args, name)
        if not (math.isfinite(value) and 0.05 <= value <= 20.0):
            raise CliError(f"--{name.replace('_', '-')} must be in [0.05, 20], got {value}")
    if not (math.isfinite(args.rate_hz) and 100.0 <= args.rate_hz <= 20000.0):
        raise CliError(f"--rate-hz must be in [100, 20000], got {args.rate_hz}")
    n_sub = DEFAULT_SUBSTEPS if args.substeps is None else args.substeps
    if not 1 <= n_sub <= 100:
        raise CliError(f"--substeps must be in 1..100, got {n_sub}")
    # the rig as designed (datasheet valve); the --valve-* and --io-delay-ticks options change only the true one
    designed = PlantParams(imperfections=not args.no_imperfections, with_bike=not args.no_bike)
    true_values: dict[str, Any] = {
        "bulk_modulus_factor": args.bulk_modulus_factor,
        "valve_gain_factor": args.valve_gain_factor,
        **_true_valve(args),
    }
    options = _plant_options(args, set(true_values))
    true_values.update(options)
    try:
        designed = replace(designed, **{k: v for k, v in options.items() if k not in DATASHEET_VALUES})
        plant = replace(designed, **true_values)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    flags = {"imperfections": not args.no_imperfections, "with_bike": not args.no_bike}
    samples, envelope = _build_reference(args, {**flags, **options})
    controller = preset(args.controller)
    datasheet = datasheet_for(designed)  # the controller's design model: never the true rig
    try:
        result = simulate(samples, plant, controller, seed=args.seed, n_sub=n_sub, datasheet=datasheet)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    report = result_report(result)
    report["envelope"] = envelope.to_dict()  # what the reference was shaped to: the server's for this plant
    if args.identify:
        report["identification"] = identification_report(result, datasheet)
    if args.json:
        sys.stdout.write(json.dumps(report) + "\n")
    else:
        _print_table(report)
    return 0


def _true_valve(args: argparse.Namespace) -> dict[str, Any]:
    """The true valve's fields that differ from the datasheet, checked against the ranges the simulation resolves."""
    from roadlab_core.rig_description import PLANT_PARAMETERS  # the same ranges a sim rig's plant gets

    out: dict[str, Any] = {}
    for name in ("valve_freq_hz", "valve_zeta", "io_delay_ticks"):
        value = getattr(args, name)
        if value is None:
            continue
        problem = PLANT_PARAMETERS[name].problem(value)
        if problem:
            raise CliError(f"--{name.replace('_', '-')} {problem}")
        out[name] = value
    return out


def _plant_options(args: argparse.Namespace, flagged: set[str]) -> dict[str, Any]:
    """The --plant KEY=VALUE options, checked with the API's own function and messages."""
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from roadlab_core.rig_description import parse_plant_assignment

    out: dict[str, Any] = {}
    for text in args.plant:
        try:
            key, value = parse_plant_assignment(text)
        except ValueError as exc:
            raise CliError(f"--plant: {exc}") from None
        flag = f"--{key.replace('_', '-')}"
        if key in flagged and key in ("valve_freq_hz", "valve_zeta", "io_delay_ticks"):
            raise CliError(f"--plant: {key} is also given as {flag}; give it once")
        out[key] = value
    return out


def identification_report(result: Any, designed: Any) -> dict[str, Any]:
    """Batch identification of the run (valve, delay, theta) vs the truth; {"error": ...} when it cannot be done."""
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from rig_worker.controllers.hydraulic_id import identify_hydraulics
    from rig_worker.controllers.spec import THETA_NAMES
    from rig_worker.sim.design import true_over_design

    rec = result.recording
    try:
        ident = identify_hydraulics(rec.x_m, rec.p_a_pa, rec.p_b_pa, rec.u_v, result.dt_s, designed)
    except ValueError as exc:
        return {"error": str(exc)}
    truth = true_over_design(result.plant, designed)
    report: dict[str, Any] = {
        "true_valve": {
            "valve_freq_hz": result.plant.valve_freq_hz,
            "valve_zeta": result.plant.valve_zeta,
            "io_delay_ticks": result.plant.io_delay_ticks,
        },
        "fitted_s": ident.fitted_s,
        "valve_model": ident.valve_model(),
        "actuators": ident.to_dict(),
    }
    for i, entry in enumerate(report["actuators"].values()):
        entry["theta_error_pct"] = {
            n: _finite(100.0 * (ident.theta[i, j] / truth[j] - 1.0)) for j, n in enumerate(THETA_NAMES)
        }
        entry["nominal_theta_error_pct"] = {
            n: _finite(100.0 * (ident.nominal_theta[i, j] / truth[j] - 1.0))
            for j, n in enumerate(THETA_NAMES)
        }
    return report


def result_report(result: Any) -> dict[str, Any]:
    """JSON-ready summary of a SimulationResult (metrics None where a value is not finite)."""
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from roadlab_core.signal.tracking import tracking_metrics
    from roadlab_core.wire.run_recording import ACTUATORS

    rec = result.recording
    names = list(rec.theta_names)
    actuators: dict[str, Any] = {}
    for i, name in enumerate(ACTUATORS):
        entry: dict[str, Any]
        ok = rec.n > 0 and all(np.all(np.isfinite(a[:, i])) for a in (rec.ref_x_m, rec.x_m, rec.u_v))
        if ok:
            m = tracking_metrics(rec.ref_x_m[:, i], rec.x_m[:, i], rec.u_v[:, i])
            entry = {k: (_finite(v) if isinstance(v, float) else v) for k, v in m.to_dict().items()}
        else:
            entry = {k: None for k in ("rmse_m", "max_error_m", "std_error_m", "u_rms_v", "relative_rmse")}
        if names:
            final = result.theta_final[i]
            entry["theta_final"] = {n: _finite(final[j]) for j, n in enumerate(names)}
            entry["theta_true"] = {n: _finite(rec.theta_true[i, j]) for j, n in enumerate(names)}
            entry["theta_error_pct"] = {
                n: _finite(100.0 * (final[j] / rec.theta_true[i, j] - 1.0)) for j, n in enumerate(names)
            }
        actuators[name] = entry
    wall = max(result.wall_s, 1e-9)
    return {
        "status": result.status,
        "reason": result.reason,
        "trips": result.trips,
        "controller": result.controller.to_dict(),
        "plant": {
            "bulk_modulus_factor": result.plant.bulk_modulus_factor,
            "valve_gain_factor": result.plant.valve_gain_factor,
            "valve_freq_hz": result.plant.valve_freq_hz,
            "valve_zeta": result.plant.valve_zeta,
            "io_delay_ticks": result.plant.io_delay_ticks,
            "double_rod": result.plant.double_rod,
            "valve_null_bias": result.plant.valve_null_bias,
            "imperfections": result.plant.imperfections,
            "with_bike": result.plant.with_bike,
        },
        # what the controller was built from (the lab's datasheet), never the simulated truth above
        "design_model": dataclasses.asdict(result.datasheet) if result.datasheet is not None else None,
        "actuators": actuators,
        "ticks_done": result.ticks_done,
        "ticks_planned": result.ticks_planned,
        "simulated_s": result.simulated_s,
        "wall_s": result.wall_s,
        "realtime_factor": result.simulated_s / wall,
    }


def _print_table(report: dict[str, Any]) -> None:
    def mm(v: float | None) -> str:
        return "-" if v is None else f"{v * 1e3:.3f}"

    print(f"status: {report['status']}" + (f" ({report['reason']})" if report["reason"] else ""))
    print(f"{'actuator':<8} {'RMSE mm':>9} {'max|e| mm':>10} {'std mm':>8} {'u_rms V':>8}")
    for name, m in report["actuators"].items():
        u = "-" if m["u_rms_v"] is None else f"{m['u_rms_v']:.3f}"
        print(f"{name:<8} {mm(m['rmse_m']):>9} {mm(m['max_error_m']):>10} {mm(m['std_error_m']):>8} {u:>8}")
    print(
        f"simulated {report['simulated_s']:.2f} s in {report['wall_s']:.3f} s wall ({report['realtime_factor']:.0f}x real time)"
    )
    if "identification" in report:
        _print_identification(report["identification"])


def _print_identification(ident: dict[str, Any]) -> None:
    if "error" in ident:
        print(f"identification: not possible ({ident['error']})")
        return
    true = ident["true_valve"]
    print(
        f"identification ({ident['fitted_s']:.1f} s fitted; true valve {true['valve_freq_hz']:g} Hz, "
        f"zeta {true['valve_zeta']:g}, {true['io_delay_ticks']} tick delay)"
    )
    print(
        f"{'actuator':<8} {'valve Hz':>9} {'zeta':>6} {'delay':>5} {'f1 err %':>9} {'f2 err %':>9} {'f3 err %':>9} "
        f"{'fit R2':>7}"
    )
    for name, a in ident["actuators"].items():
        err = {k: "-" if v is None else f"{v:+.1f}" for k, v in a["theta_error_pct"].items()}
        print(
            f"{name:<8} {a['valve_freq_hz']:>9.1f} {a['valve_zeta']:>6.3f} {a['io_delay_ticks']:>5d} "
            f"{err['f1']:>9} {err['f2']:>9} {err['f3']:>9} {a['r2']:>7.3f}"
            + (
                "  valve on the search bound: record does not fit the model"
                if a["valve_at_search_bound"]
                else ""
            )
        )
