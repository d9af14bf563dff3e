"""`roadlab damage FILE ...`: rainflow count and pseudo-damage of one channel of a recording file.

The file is read with the recording readers (RPC III, MDF4, CSV, MATLAB) in the channel's SI unit
(an accelerometer in g is counted in m/s^2). Pseudo-damage is sum(n_i * S_i^k) with S_i the cycle
RANGE in that unit and C = 1, for each slope k (default 3, 5 and 8). Contract in the design card
outside the repository (../shared/ARCHITECTURE.md): the JSON holds ``cycles`` (half cycles as 0.5),
``pseudo_damage`` (k -> value) and ``settings``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from roadlab_core.cli import CliError
from roadlab_core.fatigue import (
    DEFAULT_N_EQ,
    DEFAULT_SLOPES,
    METHODS,
    RESIDUES,
    CountSettings,
    channel_damage,
    from_to_matrix,
    range_mean_matrix,
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, help="recording file (.rsp/.tim RPC III, .mf4 MDF4, .csv, .mat)")
    parser.add_argument("--channel", help="channel name (CSV: column name); default: the first channel")
    parser.add_argument(
        "--k",
        type=float,
        action="append",
        metavar="K",
        help="Basquin slope, repeat for several (default 3, 5 and 8)",
    )
    parser.add_argument(
        "--method",
        choices=METHODS,
        default="astm",
        help="astm: ASTM E1049-85 3-point; four-point: DIN 45667 / ISO 12110-2 (default astm)",
    )
    parser.add_argument(
        "--residue",
        choices=RESIDUES,
        default="half",
        help="open cycles at the end: half cycles, repeated block, full cycles, or none (default half)",
    )
    parser.add_argument(
        "--hysteresis",
        type=float,
        default=None,
        metavar="H",
        help="hysteresis gate, channel unit (default: 1 class)",
    )
    parser.add_argument(
        "--class-count", type=int, default=None, metavar="N", help="classes (default 1000 over the span)"
    )
    parser.add_argument(
        "--class-width", type=float, default=None, metavar="W", help="class width, channel unit"
    )
    parser.add_argument(
        "--class-offset", type=float, default=None, metavar="X", help="lower edge of the first class"
    )
    parser.add_argument(
        "--start", type=float, default=None, metavar="S", help="window start, s from the first sample"
    )
    parser.add_argument(
        "--end", type=float, default=None, metavar="S", help="window end, s from the first sample"
    )
    parser.add_argument(
        "--n-eq",
        type=float,
        default=DEFAULT_N_EQ,
        metavar="N",
        help="cycles of the damage-equivalent range (1e6)",
    )
    parser.add_argument(
        "--matrix",
        type=int,
        default=0,
        metavar="BINS",
        help="add range-mean and from-to matrices with BINS bins",
    )
    parser.add_argument(
        "--sample-rate",
        type=float,
        default=None,
        metavar="HZ",
        help="sample rate of a CSV/MAT file without time column",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from server.recordings.readers import pick_channel, read_recording

    path: Path = args.file
    if not path.is_file():
        raise CliError(f"no such file: {path}")
    settings = CountSettings(
        method=args.method,
        residue=args.residue,
        hysteresis=args.hysteresis,
        class_count=args.class_count,
        class_width=args.class_width,
        class_offset=args.class_offset,
    )
    if args.matrix < 0 or args.matrix > 512:
        raise CliError(f"--matrix must be 0..512 bins, got {args.matrix}")
    recording = read_recording(path, path.name, sample_rate_hz=args.sample_rate)
    channel = pick_channel(recording.channels, args.channel)
    samples, t0, t1 = _window(channel, args.start, args.end)
    slopes = tuple(args.k) if args.k else DEFAULT_SLOPES
    dmg = channel_damage(samples, settings, slopes, n_eq=args.n_eq, sample_rate_hz=channel.sample_rate_hz)
    payload: dict[str, Any] = {
        "file": str(path),
        "channel": channel.name,
        "unit": channel.unit,
        "window_s": [t0, t1],
        "n": int(samples.size),
        **dmg.to_dict(),
    }
    payload["duration_s"] = t1 - t0
    payload["pseudo_damage_unit"] = f"({channel.unit})^k"
    if args.matrix:
        payload["range_mean_matrix"] = range_mean_matrix(dmg.count, args.matrix, args.matrix).to_dict()
        payload["from_to_matrix"] = from_to_matrix(dmg.count, args.matrix).to_dict()
    if args.json:
        json.dump(payload, sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(_summary(payload))
    return 0


def _window(channel: Any, start: float | None, end: float | None) -> tuple[np.ndarray, float, float]:
    """Samples between start and end [s from the first sample], and the window's times."""
    x = np.asarray(channel.samples, dtype=np.float64)
    if channel.time_s is not None:
        t = np.asarray(channel.time_s, dtype=np.float64) - float(channel.time_s[0])
    else:
        t = np.arange(x.size) / float(channel.sample_rate_hz)
    duration = float(t[-1]) if t.size else 0.0
    a = 0.0 if start is None else float(start)
    b = duration if end is None else float(end)
    if a > duration:
        raise CliError(f"--start {a:g} s is after the end of the channel ({duration:g} s)")
    if not (0.0 <= a < b):
        raise CliError(f"the window must satisfy 0 <= start < end, got {a:g} .. {b:g} s")
    keep = (t >= a) & (t <= b)
    if keep.sum() < 2:
        raise CliError(f"the window {a:g} .. {b:g} s holds fewer than 2 samples")
    tk = t[keep]
    return x[keep], float(tk[0]), float(tk[-1])


def _summary(p: dict[str, Any]) -> str:
    s = p["settings"]
    unit = p["unit"]
    lines = [
        f"{p['file']}  channel {p['channel']} [{unit}], {p['window_s'][0]:.3f}..{p['window_s'][1]:.3f} s, {p['n']} samples",
        f"rainflow {s['method']}, residue {s['residue']}, hysteresis {s['hysteresis']:.4g} {unit}, "
        f"{s['class_count']} classes of {s['class_width']:.4g} {unit}",
        f"cycles {p['cycles']:g} (half cycles as 0.5), largest range {p['max_range']:.4g} {unit}",
        f"{'k':>5}  {'sum n S^k [(' + unit + ')^k]':>24}  {'S_eq at ' + format(p['n_eq'], 'g') + ' cycles':>22}",
    ]
    for k, d in p["pseudo_damage"].items():
        lines.append(f"{k:>5}  {d:24.6g}  {p['damage_equivalent_range'][k]:18.4g} {unit}")
    lines.append(
        "pseudo-damage: S = cycle range in the channel's SI unit, C = 1 (compare signals of one channel)"
    )
    return "\n".join(lines) + "\n"
