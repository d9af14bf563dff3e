"""`roadlab fit FILE ...`: harmonic fit of one channel of a recording file, as JSON or a readable summary.

The file is read with the recording readers (RPC III, MDF4, CSV, MATLAB), the channel is
preprocessed (linear detrend, zero-phase band-pass, optional resampling, time window, window
mean removed; every step reported), then fitted with the estimated-frequency method (default)
or the FFT-bins baseline, optionally segmented and/or to a target R^2. Quantities are SI in
the channel's unit (an accelerometer in g is reported in m/s^2).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from roadlab_core.cli import CliError
from roadlab_core.signal.harmonic_fit import DEFAULT_K, METHODS, HarmonicFit
from roadlab_core.signal.preprocess import DEFAULT_BAND_HZ, DEFAULT_FILTER_ORDER, Preprocessed, preprocess
from roadlab_core.signal.segmented import DEFAULT_OVERLAP_S, DEFAULT_WINDOW_S, SegmentedFit, fit_model


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, help="recording file (.rsp/.tim RPC III, .mf4 MDF4, .csv, .mat)")
    parser.add_argument("--channel", help="channel name (CSV: column name); default: the first channel")
    parser.add_argument(
        "--start", type=float, default=None, metavar="S", help="window start, s from the first sample"
    )
    parser.add_argument(
        "--end", type=float, default=None, metavar="S", help="window end, s from the first sample"
    )
    parser.add_argument(
        "--frequencies",
        type=int,
        default=DEFAULT_K,
        metavar="K",
        help=f"number of frequencies (default {DEFAULT_K}; the maximum per fit with --target-r2)",
    )
    parser.add_argument(
        "--band",
        type=float,
        nargs=2,
        default=list(DEFAULT_BAND_HZ),
        metavar=("LOW", "HIGH"),
        help="band-pass and fit band, Hz (default 0.5 25)",
    )
    parser.add_argument(
        "--method", choices=METHODS, default="estimated", help="frequency selection (default estimated)"
    )
    parser.add_argument(
        "--segmented", action="store_true", help="overlapping windows blended smoothly (long records)"
    )
    parser.add_argument(
        "--segment-window", type=float, default=DEFAULT_WINDOW_S, metavar="S", help="segment length, s"
    )
    parser.add_argument(
        "--segment-overlap", type=float, default=DEFAULT_OVERLAP_S, metavar="S", help="segment blend, s"
    )
    parser.add_argument(
        "--target-r2", type=float, default=None, metavar="X", help="smallest K reaching this R^2"
    )
    parser.add_argument(
        "--sample-rate",
        type=float,
        default=None,
        metavar="HZ",
        help="sample rate of a CSV/MAT file without time column",
    )
    parser.add_argument(
        "--resample", type=float, default=None, metavar="HZ", help="resample to this rate before fitting"
    )
    parser.add_argument(
        "--filter-order", type=int, default=DEFAULT_FILTER_ORDER, help="Butterworth design order"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from server.recordings.readers import pick_channel, read_recording

    path: Path = args.file
    if not path.is_file():
        raise CliError(f"no such file: {path}")
    if args.frequencies < 1:
        raise CliError(f"--frequencies must be at least 1, got {args.frequencies}")
    if args.target_r2 is not None and args.method != "estimated":
        raise CliError("--target-r2 needs --method estimated")
    recording = read_recording(path, path.name, sample_rate_hz=args.sample_rate)
    channel = pick_channel(recording.channels, args.channel)
    samples, rate_hz, resampled = _uniform(channel)
    band = (float(args.band[0]), float(args.band[1]))
    pre = preprocess(
        samples,
        rate_hz,
        band_hz=band,
        filter_order=args.filter_order,
        resample_hz=args.resample,
        start_s=args.start,
        end_s=args.end,
    )
    result = _fit(pre, args, band)
    payload = _payload(result, pre, args, channel, band, resampled)
    if args.json:
        json.dump(payload, sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(_summary(payload, result))
    return 0


def _uniform(channel: Any) -> tuple[np.ndarray, float, bool]:
    """(samples, rate Hz, resampled?) on a uniform grid; irregular channels are interpolated at their median rate."""
    if channel.time_s is None:
        return np.asarray(channel.samples, dtype=float), float(channel.sample_rate_hz), False
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from server.recordings.resample import resample_uniform

    samples, rate_hz, _start = resample_uniform(channel.time_s, channel.samples)
    return samples, rate_hz, True


def _fit(
    pre: Preprocessed, args: argparse.Namespace, band: tuple[float, float]
) -> HarmonicFit | SegmentedFit:
    return fit_model(
        pre.time_s,
        pre.samples,
        k=args.frequencies,
        method=args.method,
        band_hz=band,
        segmented=args.segmented,
        window_s=args.segment_window,
        overlap_s=args.segment_overlap,
        target_r2=args.target_r2,
    )


def _payload(
    result: HarmonicFit | SegmentedFit,
    pre: Preprocessed,
    args: argparse.Namespace,
    channel: Any,
    band: tuple[float, float],
    resampled: bool,
) -> dict[str, Any]:
    common: dict[str, Any] = {
        "file": str(args.file),
        "channel": channel.name,
        "unit": channel.unit,
        "window_s": [pre.t0_s, pre.t0_s + pre.duration_s],
        "band_hz": list(band),
        "n": pre.n,
        "sample_rate_hz": pre.sample_rate_hz,
        "interpolated_to_uniform": resampled,
        "preprocessing": pre.steps_as_dicts(),
        "clipping": None if pre.clipping is None else pre.clipping.to_dict(),
    }
    if isinstance(result, SegmentedFit):
        data = result.to_dict()
        segments = result.model.segments
        return {
            **data,
            **common,
            "k": args.frequencies,
            # per segment: one list of frequencies / coefficients for each window
            "frequencies_hz": [s.frequencies_hz.tolist() for s in segments],
            "cos": [s.cos.tolist() for s in segments],
            "sin": [s.sin.tolist() for s in segments],
            "target_r2": args.target_r2,
        }
    data = result.to_dict()
    data.pop("n_samples", None)
    return {**data, **common, "reached_target": result.reached_target}


def _summary(payload: dict[str, Any], result: HarmonicFit | SegmentedFit) -> str:
    unit = payload["unit"]
    w0, w1 = payload["window_s"]
    lines = [
        f"{payload['file']}  channel {payload['channel']} [{unit}]",
        f"window {w0:.3f}..{w1:.3f} s, {payload['n']} samples at {payload['sample_rate_hz']:g} Hz, "
        f"band {payload['band_hz'][0]:g}..{payload['band_hz'][1]:g} Hz",
        f"method {payload['method']}"
        + (f", segmented: {result.model.n_segments} windows" if isinstance(result, SegmentedFit) else "")
        + f", {result.k_total if isinstance(result, SegmentedFit) else result.k} frequencies",
        f"R^2  {payload['r2']:.4f}",
        f"RMSE {payload['rmse']:.4g} {unit}",
        f"MAE  {payload['mae']:.4g} {unit}",
        f"fit time {payload['seconds']:.3f} s",
    ]
    clipping = payload.get("clipping")
    if clipping and clipping["suspected"]:
        lines.append(
            f"warning: {clipping['runs']} runs of samples stuck at the extremes (possible clipping, "
            f"{100 * clipping['fraction']:.2f} % of the record)"
        )
    if isinstance(result, HarmonicFit):
        series = result.series
        top = np.argsort(series.amplitudes)[::-1][:10]
        lines.append(f"largest harmonics (f [Hz], amplitude [{unit}]):")
        lines.extend(f"  {series.frequencies_hz[i]:8.4f}  {series.amplitudes[i]:.4g}" for i in top)
    return "\n".join(lines) + "\n"
