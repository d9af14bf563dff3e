"""Harmonic-fit benchmark on the Belgian-block RPC III file: FFT-bins baseline vs estimated frequencies, segmented model.

Per channel (6 wheel accelerations, m/s^2), preprocessed as `roadlab fit` does (linear
detrend, zero-phase Butterworth band-pass 0.5-25 Hz on the whole record, window, window mean
removed), K = 72:

* windows of 10, 30 and 60 s starting at 0 s (``--all-windows``: every non-overlapping window
  of each length, reported as mean and worst case): R^2, RMSE, MAE and time of the FFT-bins
  baseline and of the estimated-frequency fit;
* the segmented model on the full 300 s: K = 72 per ~10 s window (2 s overlaps, for
  information), and with each window fitted to a target R^2 of 0.98 (K <= 160; the
  configuration held to the segmented target);
* the time of a K = 72 fit of 60 s at 256 Hz (15 360 samples), best of 3, as wall time and as
  CPU time of this process (BLAS limited to one thread, so CPU time = one core's time even
  when other jobs share the machine).

Targets (issue 3): estimated R^2 >= baseline + 0.02 on every window; >= 0.945 on the 10 s
windows of LF and RF; segmented >= 0.97 on 300 s; the 60 s fit in under 1 s on one core.

    .venv/bin/python benchmarks/fit.py [--json] [--all-windows] [--channels LF,RF]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from roadlab_core.signal.harmonic_fit import fit_estimated, fit_fft_bins  # noqa: E402
from roadlab_core.signal.preprocess import preprocess  # noqa: E402
from roadlab_core.signal.segmented import fit_segmented  # noqa: E402
from server.recordings.readers import read_recording  # noqa: E402

BELGIAN = ROOT.parent / "shared" / "data" / "belgian-block-rpc3" / "belgian_block_20kph_pass02.rsp"
BAND_HZ = (0.5, 25.0)
K = 72
WINDOWS_S = (10.0, 30.0, 60.0)
FRONT = ("LF", "RF")
TARGET_DELTA_R2 = 0.02
TARGET_FRONT_10S_R2 = 0.945
TARGET_SEGMENTED_R2 = 0.97
TARGET_60S_SECONDS = 1.0
TARGET_CONFIG = "R^2>=0.98 per window, K<=160"  # the segmented configuration held to the target


def short_name(name: str) -> str:
    """'WFT1@LF_Z_Acceler.RN_1' -> 'LF'."""
    return name.split("@", 1)[-1].split("_", 1)[0]


def timed(fn: Any, *args: Any, **kwargs: Any) -> tuple[Any, float, float]:
    """(result, wall s, CPU s of this process)."""
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - w0, time.process_time() - c0


def window_rows(channel: Any, length_s: float, all_windows: bool) -> dict[str, Any]:
    duration = channel.samples.size / channel.sample_rate_hz
    count = int(duration // length_s) if all_windows else 1
    per: list[dict[str, float]] = []
    for i in range(count):
        start = i * length_s
        pre = preprocess(
            channel.samples, channel.sample_rate_hz, band_hz=BAND_HZ, start_s=start, end_s=start + length_s
        )
        base, base_wall, base_cpu = timed(fit_fft_bins, pre.time_s, pre.samples, K, band_hz=BAND_HZ)
        est, est_wall, est_cpu = timed(fit_estimated, pre.time_s, pre.samples, K, band_hz=BAND_HZ)
        per.append(
            {
                "start_s": start,
                "base_r2": base.r2, "base_rmse": base.rmse, "base_mae": base.mae,
                "base_wall_s": base_wall, "base_cpu_s": base_cpu,
                "est_r2": est.r2, "est_rmse": est.rmse, "est_mae": est.mae,
                "est_wall_s": est_wall, "est_cpu_s": est_cpu,
                "delta_r2": est.r2 - base.r2,
            }
        )  # fmt: skip
    keys = per[0].keys() - {"start_s"}
    summary = {key: float(np.mean([p[key] for p in per])) for key in keys}
    summary["min_est_r2"] = float(min(p["est_r2"] for p in per))
    summary["min_delta_r2"] = float(min(p["delta_r2"] for p in per))
    return {"window_s": length_s, "windows": count, **summary, "per_window": per}


def segmented_rows(channel: Any) -> list[dict[str, Any]]:
    pre = preprocess(channel.samples, channel.sample_rate_hz, band_hz=BAND_HZ)
    rows = []
    for label, kwargs in (
        ("K=72 per window", {"k": K}),
        (TARGET_CONFIG, {"k": 160, "target_r2": 0.98}),
    ):
        fit, wall, cpu = timed(fit_segmented, pre.time_s, pre.samples, window_s=10.0, overlap_s=2.0, band_hz=BAND_HZ,
                               **kwargs)  # fmt: skip
        rows.append(
            {
                "config": label, "duration_s": pre.duration_s, "r2": fit.r2, "rmse": fit.rmse, "mae": fit.mae,
                "segments": fit.model.n_segments, "k_total": fit.k_total, "wall_s": wall, "cpu_s": cpu,
            }
        )  # fmt: skip
    return rows


def timing_60s(channel: Any) -> dict[str, float]:
    pre = preprocess(channel.samples, channel.sample_rate_hz, band_hz=BAND_HZ, start_s=0.0, end_s=60.0)
    runs = [timed(fit_estimated, pre.time_s, pre.samples, K, band_hz=BAND_HZ)[1:] for _ in range(3)]
    base = [timed(fit_fft_bins, pre.time_s, pre.samples, K, band_hz=BAND_HZ)[1:] for _ in range(3)]
    return {
        "n_samples": pre.n,
        "sample_rate_hz": pre.sample_rate_hz,
        "est_wall_s": min(r[0] for r in runs),
        "est_cpu_s": min(r[1] for r in runs),
        "base_wall_s": min(r[0] for r in base),
        "base_cpu_s": min(r[1] for r in base),
    }


def check_targets(results: dict[str, Any]) -> list[dict[str, Any]]:
    checks = []
    worst_delta = min(w["min_delta_r2"] for ch in results["channels"] for w in ch["fits"])
    checks.append({"target": f"estimated R^2 >= baseline + {TARGET_DELTA_R2} on every window",
                   "value": worst_delta, "ok": worst_delta >= TARGET_DELTA_R2})  # fmt: skip
    fronts = [w["min_est_r2"] for ch in results["channels"] if ch["channel"] in FRONT for w in ch["fits"]
              if w["window_s"] == 10.0]  # fmt: skip
    if fronts:
        checks.append({"target": f"estimated R^2 >= {TARGET_FRONT_10S_R2} on 10 s windows of LF, RF",
                       "value": min(fronts), "ok": min(fronts) >= TARGET_FRONT_10S_R2})  # fmt: skip
    worst = min(
        s["r2"] for ch in results["channels"] for s in ch["segmented"] if s["config"] == TARGET_CONFIG
    )
    checks.append({"target": f"segmented ({TARGET_CONFIG}) R^2 >= {TARGET_SEGMENTED_R2} on 300 s",
                   "value": worst, "ok": worst >= TARGET_SEGMENTED_R2})  # fmt: skip
    cpu = results["timing_60s"]["est_cpu_s"]
    checks.append({"target": f"K=72, 60 s at 256 Hz in < {TARGET_60S_SECONDS} s on one core (CPU s)",
                   "value": cpu, "ok": cpu < TARGET_60S_SECONDS})  # fmt: skip
    return checks


def print_table(results: dict[str, Any]) -> None:
    unit = results["unit"]
    print(f"Harmonic fit, {results['file']}, band {BAND_HZ[0]}-{BAND_HZ[1]} Hz, K = {K}; RMSE, MAE in {unit}")
    print(f"windows: {'all non-overlapping (mean; min)' if results['all_windows'] else 'starting at 0 s'}\n")
    head = (f"{'ch':<3} {'T[s]':>4} {'n':>3} | {'base R2':>7} {'RMSE':>6} {'MAE':>6} {'t[s]':>5} | "
            f"{'est R2':>7} {'min':>6} {'RMSE':>6} {'MAE':>6} {'t[s]':>5} | {'dR2':>6} {'min dR2':>7}")  # fmt: skip
    print(head)
    print("-" * len(head))
    for ch in results["channels"]:
        for w in ch["fits"]:
            print(
                f"{ch['channel']:<3} {w['window_s']:>4.0f} {w['windows']:>3} | {w['base_r2']:>7.4f} {w['base_rmse']:>6.3f} "
                f"{w['base_mae']:>6.3f} {w['base_wall_s']:>5.2f} | {w['est_r2']:>7.4f} {w['min_est_r2']:>6.4f} "
                f"{w['est_rmse']:>6.3f} {w['est_mae']:>6.3f} {w['est_wall_s']:>5.2f} | {w['delta_r2']:>+6.4f} "
                f"{w['min_delta_r2']:>+7.4f}"
            )
    print("\nSegmented model on the full record (windows ~10 s, overlap 2 s)")
    head = f"{'ch':<3} {'config':<30} {'R2':>7} {'RMSE':>6} {'MAE':>6} {'segs':>4} {'K total':>7} {'wall[s]':>7} {'cpu[s]':>6}"
    print(head)
    print("-" * len(head))
    for ch in results["channels"]:
        for s in ch["segmented"]:
            print(f"{ch['channel']:<3} {s['config']:<30} {s['r2']:>7.4f} {s['rmse']:>6.3f} {s['mae']:>6.3f} "
                  f"{s['segments']:>4} {s['k_total']:>7} {s['wall_s']:>7.2f} {s['cpu_s']:>6.2f}")  # fmt: skip
    t = results["timing_60s"]
    print(f"\nK = 72 on 60 s ({t['n_samples']} samples at {t['sample_rate_hz']:g} Hz), best of 3: "
          f"estimated {t['est_cpu_s']:.3f} s CPU / {t['est_wall_s']:.3f} s wall; "
          f"FFT bins {t['base_cpu_s']:.3f} s CPU / {t['base_wall_s']:.3f} s wall")  # fmt: skip
    print("\nTargets")
    for c in results["targets"]:
        print(f"  [{'ok' if c['ok'] else 'MISS'}] {c['target']}: {c['value']:.4f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--json", action="store_true", help="print the results as one JSON object")
    parser.add_argument(
        "--all-windows", action="store_true", help="every non-overlapping window, not just the first"
    )
    parser.add_argument("--channels", default=None, help="comma-separated short names (LF,RF,LM,RM,LR,RR)")
    args = parser.parse_args(argv)
    recording = read_recording(BELGIAN, BELGIAN.name)
    wanted = None if args.channels is None else {c.strip().upper() for c in args.channels.split(",")}
    channels = [c for c in recording.channels if wanted is None or short_name(c.name) in wanted]
    if not channels:
        parser.error(f"no channel matches {args.channels!r}")
    # warm-up: numba kernels load from their cache once per process
    warm = preprocess(
        channels[0].samples, channels[0].sample_rate_hz, band_hz=BAND_HZ, start_s=0.0, end_s=10.0
    )
    fit_estimated(warm.time_s, warm.samples, 4, band_hz=BAND_HZ)
    results: dict[str, Any] = {
        "file": BELGIAN.name,
        "unit": channels[0].unit,
        "band_hz": list(BAND_HZ),
        "k": K,
        "all_windows": args.all_windows,
        "channels": [],
    }
    for channel in channels:
        results["channels"].append(
            {
                "channel": short_name(channel.name),
                "name": channel.name,
                "fits": [window_rows(channel, length, args.all_windows) for length in WINDOWS_S],
                "segmented": segmented_rows(channel),
            }
        )
    results["timing_60s"] = timing_60s(channels[0])
    results["targets"] = check_targets(results)
    if not args.json:
        for ch in results["channels"]:
            for w in ch["fits"]:
                w.pop("per_window")
    if args.json:
        print(json.dumps(results, indent=1))
    else:
        print_table(results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
