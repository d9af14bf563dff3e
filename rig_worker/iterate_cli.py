"""`roadlab iterate`: drive iteration on the simulated rig against a response target, scores as JSON.

The target CSV holds a time column (t [s]) and one column per response channel named as the
rig records it (`axle_front_acc`, `axle_rear_acc`, `body_acc` in m/s^2, `body_pitch_acc` in
rad/s^2; a header may carry the unit in brackets, `axle_front_acc [g]`, and g is converted).
It is resampled to the loop rate. The iteration (rig_worker/drive_iteration.py) identifies the
rig with band-limited noise, then plays the first drive and the updates as runs through the
controller and the safety supervisor; `--drive-out FILE` writes the best drive as a
displacement CSV (t, x_front, x_rear) that `roadlab simulate --reference` and the server take.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from roadlab_core.cli import CliError
from roadlab_core.loop_rate import LOOP_RATE_HZ

G_M_S2 = 9.80665  # standard gravity [m/s^2]
UNITS: dict[str, tuple[str, float]] = {  # accepted unit -> (SI unit, factor to SI)
    "m/s^2": ("m/s^2", 1.0),
    "m/s2": ("m/s^2", 1.0),
    "g": ("m/s^2", G_M_S2),
    "rad/s^2": ("rad/s^2", 1.0),
    "rad/s2": ("rad/s^2", 1.0),
}
TIME_COLUMNS = ("t", "t_s", "time", "time_s")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from rig_worker.simulate_cli import CONTROLLER_CHOICES

    parser.add_argument(
        "--target", required=True, type=Path, help="CSV: t [s] and one column per response channel"
    )
    parser.add_argument(
        "--channels",
        default="axle_front_acc,axle_rear_acc",
        help="comma-separated response channels to replicate",
    )
    parser.add_argument("--controller", default="adaptive", choices=CONTROLLER_CHOICES, help="inner loop")
    parser.add_argument(
        "--plant",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a parameter of the simulated rig (repeatable)",
    )
    parser.add_argument(
        "--band",
        nargs=2,
        type=float,
        default=(0.5, 30.0),
        metavar=("LOW", "HIGH"),
        help="corrected band [Hz]",
    )
    parser.add_argument("--alpha", type=float, default=0.8, help="update gain in (0, 1]")
    parser.add_argument("--first-level", type=float, default=0.5, help="level of the first drive in (0, 1]")
    parser.add_argument("--max-iterations", type=int, default=5, help="drive updates after the first drive")
    parser.add_argument(
        "--rms-target", type=float, default=0.05, help="stop at this relative RMS error per channel"
    )
    parser.add_argument(
        "--damage-tolerance",
        type=float,
        default=0.1,
        help="stop only with the pseudo-damage ratio (k = 5) within 1 +/- this; 0 = not a target",
    )
    parser.add_argument(
        "--peak-tolerance",
        type=float,
        default=0.0,
        help="also stop only with |peak error| <= this; 0 = not a target",
    )
    parser.add_argument(
        "--psd-tolerance",
        type=float,
        default=0.0,
        help="also stop only with every band's PSD ratio within 1 +/- this; 0 = not a target",
    )
    parser.add_argument(
        "--identification-s", type=float, default=60.0, help="length of each identification run [s]"
    )
    parser.add_argument(
        "--regularisation",
        type=float,
        default=0.05,
        help="Tikhonov parameter, relative to the largest singular value",
    )
    parser.add_argument("--seed", type=int, default=1, help="noise seed")
    parser.add_argument(
        "--drive-out", type=Path, default=None, help="write the best drive as t, x_front, x_rear CSV [s, m]"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def read_target(data: bytes, channels: tuple[str, ...]) -> tuple[np.ndarray, dict[str, str]]:
    """The target (N, p) at the loop rate in SI, and each channel's SI unit; CliError with the reason otherwise."""
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from roadlab_core.errors import InvalidInput
    from roadlab_core.iteration.plan import resample_target
    from roadlab_core.rig_description import RESPONSE_NAMES, RESPONSE_UNITS

    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise CliError("target CSV is not UTF-8 text") from None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if len(lines) < 3:
        raise CliError("target CSV: need a header line and at least two data rows")
    delimiter = ";" if lines[0].count(";") > lines[0].count(",") else ("\t" if "\t" in lines[0] else ",")
    rows = list(csv.reader(io.StringIO("\n".join(lines)), delimiter=delimiter))
    names, units = [], []
    for col in rows[0]:
        name, _, unit = col.strip().partition("[")
        names.append(name.strip())
        units.append(unit.rstrip("]").strip() or None)
    t_col = next((i for i, n in enumerate(names) if n in TIME_COLUMNS), None)
    if t_col is None:
        raise CliError(
            f"target CSV: no time column (one of {', '.join(TIME_COLUMNS)}) in the header {rows[0]!r}"
        )
    expected = dict(zip(RESPONSE_NAMES, RESPONSE_UNITS, strict=True))
    cols, factors, si = [], [], {}
    for ch in channels:
        if ch not in names:
            raise CliError(f"target CSV has no column {ch!r} (columns: {', '.join(names)})")
        i = names.index(ch)
        unit = units[i] or expected[ch]
        if unit not in UNITS or UNITS[unit][0] != expected[ch]:
            raise CliError(
                f"target column {ch!r} is in {unit!r}; the rig records it in {expected[ch]} (or g)"
            )
        cols.append(i)
        factors.append(UNITS[unit][1])
        si[ch] = expected[ch]
    values = np.empty((len(rows) - 1, 1 + len(cols)))
    for r, row in enumerate(rows[1:], start=2):
        try:
            values[r - 2] = [float(row[c]) for c in (t_col, *cols)]
        except (ValueError, IndexError):
            raise CliError(f"target CSV: row {r} is not numeric in the time and target columns") from None
    try:
        target = resample_target([(values[:, 0], values[:, 1 + j] * factors[j]) for j in range(len(cols))])
    except InvalidInput as exc:
        raise CliError(f"target CSV: {exc.detail}") from None
    return target, si


def _plant(args: argparse.Namespace) -> dict[str, Any]:
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from roadlab_core.rig_description import parse_plant_assignment

    out: dict[str, Any] = {"double_rod": False}  # the paper's rig unless told otherwise
    for text in args.plant:
        try:
            key, value = parse_plant_assignment(text)
        except ValueError as exc:
            raise CliError(f"--plant: {exc}") from None
        out[key] = value
    return out


def run(args: argparse.Namespace) -> int:
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from rig_worker.controllers.presets import preset
    from rig_worker.drive_iteration import IterationSettings, RunRefused, SimulatedRig, run_drive_iteration
    from rig_worker.plant.params import PlantParams
    from roadlab_core.iteration import StopRules
    from roadlab_core.signal.envelope import envelope_for_plant

    channels = tuple(c.strip() for c in args.channels.split(",") if c.strip())
    if not args.target.is_file():
        raise CliError(f"target file not found: {args.target}")
    for name, lo, hi in (("alpha", 0.0, 1.0), ("first_level", 0.0, 1.0)):
        v = getattr(args, name)
        if not (math.isfinite(v) and lo < v <= hi):
            raise CliError(f"--{name.replace('_', '-')} must be in (0, 1], got {v}")
    if not 0 <= args.max_iterations <= 50:
        raise CliError(f"--max-iterations must be 0..50, got {args.max_iterations}")
    plant_keys = _plant(args)
    try:
        plant = PlantParams(**plant_keys)
        envelope = envelope_for_plant(plant_keys)
        stop = StopRules(
            rms_error=args.rms_target,
            damage_tolerance=args.damage_tolerance or None,
            peak_error=args.peak_tolerance or None,
            psd_tolerance=args.psd_tolerance or None,
            max_iterations=args.max_iterations,
        )
        settings = IterationSettings(
            channels=channels,
            band_hz=(float(args.band[0]), float(args.band[1])),
            noise_band_hz=(min(0.3, float(args.band[0])), min(max(40.0, float(args.band[1]) * 1.2), 450.0)),
            identification_s=args.identification_s,
            alpha=args.alpha,
            first_level=args.first_level,
            regularisation=args.regularisation,
            stop=stop,
            seed=args.seed,
        )
        target, units = read_target(args.target.read_bytes(), channels)
        rig = SimulatedRig(plant, preset(args.controller), envelope, channels=channels, seed=args.seed + 1000)
        outcome = run_drive_iteration(rig, target, settings)
    except RunRefused as exc:
        raise CliError(exc.detail) from None
    except ValueError as exc:  # InvalidInput and PlantParams' checks: one line
        raise CliError(str(exc)) from None
    report = {"controller": args.controller, "channels": list(channels), "units": units, **outcome.to_dict()}
    if args.drive_out is not None:
        _write_drive(args.drive_out, outcome.result.best.drive)  # about mid-stroke, as references are given
        report["drive_out"] = str(args.drive_out)
    if args.json:
        sys.stdout.write(json.dumps(report) + "\n")
    else:
        _print(report)
    return 0


def _write_drive(path: Path, drive: np.ndarray) -> None:
    t = np.arange(drive.shape[0]) / LOOP_RATE_HZ
    lines = ["t,x_front,x_rear"] + [
        f"{t[k]:.6f},{drive[k, 0]:.9g},{drive[k, 1]:.9g}" for k in range(drive.shape[0])
    ]
    try:
        path.write_text("\n".join(lines) + "\n")
    except OSError as exc:
        raise CliError(f"cannot write {path}: {exc.strerror}") from None


def _print(report: dict[str, Any]) -> None:
    print(
        f"controller {report['controller']}, {report['runs']} runs ({report['rig_s']:.0f} s on the rig), {report['stop_reason']}"
    )
    print(
        f"{'it':>3} "
        + " ".join(f"{c + ' rms err':>22}" for c in report["channels"])
        + "  (in the corrected band)"
    )
    for it in report["iterations"]:
        print(f"{it['index']:>3} " + " ".join(f"{ch['rms_error']:>22.3f}" for ch in it["channels"]))
