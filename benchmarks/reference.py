"""Reference benchmark: shaping and 1 kHz sampling time, and derivative accuracy, against plain baselines.

Cases (Belgian-block RPC III record, channel LF, band 0.5-25 Hz, K = 72, rear delay 0.1 s,
scaled to the default envelope):
  harmonic 10 s    one HarmonicSeries fitted to 100-110 s
  segmented 300 s  the segmented model of the whole record (10 s windows, 2 s blends)
For each: `shape_reference` and `sample(1000 Hz)` with this implementation (all four orders
from one cos/sin evaluation, compiled recurrence on grids) and with the baseline (the same
shaping, but the source evaluated through its own `displacement(t, order)` once per order),
and the largest difference between the two references per signal, relative to its peak
(for the single series most of it is a constant: the baseline takes the window mean by
trapezoids, this implementation exactly).

Sampled displacement: a band-limited analytic signal (30 sinusoids, 0.5-25 Hz) sampled at
1 kHz, derivatives from `SampledDisplacement` (degree-7 least-squares spline) vs repeated
central differences (`np.gradient`), error relative to the analytic peak, with and without
1 um white noise.

    .venv/bin/python benchmarks/reference.py [--json] [--quick]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
BELGIAN = ROOT.parent / "shared" / "data" / "belgian-block-rpc3" / "belgian_block_20kph_pass02.rsp"
SIGNALS = ("x", "v", "a", "jerk")


class Opaque:
    """Hides the source's type, so the reference code can only call `displacement(t, order)`."""

    def __init__(self, source: Any) -> None:
        self._source = source

    def displacement(self, t: Any, order: int = 0) -> Any:
        return self._source.displacement(t, order)


def _lf_channel() -> tuple[np.ndarray, float]:
    from server.recordings.readers import read_recording

    rec = read_recording(BELGIAN, BELGIAN.name)
    ch = next(c for c in rec.channels if "LF" in c.name)
    return np.asarray(ch.samples, dtype=float), float(ch.sample_rate_hz)


def _models(quick: bool) -> list[tuple[str, Any, tuple[float, float]]]:
    from roadlab_core.signal.harmonic_fit import fit_estimated
    from roadlab_core.signal.preprocess import preprocess
    from roadlab_core.signal.segmented import fit_segmented

    samples, fs = _lf_channel()
    win = preprocess(samples, fs, start_s=100.0, end_s=110.0)
    series = fit_estimated(win.time_s, win.samples, 72, band_hz=(0.5, 25.0)).series
    out: list[tuple[str, Any, tuple[float, float]]] = [("harmonic 10 s", series, (100.0, 110.0))]
    full = preprocess(samples, fs, end_s=60.0 if quick else None)  # None: the whole record
    seg = fit_segmented(full.time_s, full.samples, k=72, band_hz=(0.5, 25.0)).model
    out.append((f"segmented {full.duration_s:.0f} s", seg, seg.span_s))
    return out


def _shape_and_sample(source: Any, domain: tuple[float, float]) -> tuple[float, float, Any]:
    from roadlab_core.signal.reference import ShapingOptions, delayed_pair, shape_reference

    opts = ShapingOptions(scale_to_fit=True, scale_to_velocity=True, scale_to_acceleration=True)
    t0 = time.perf_counter()
    ref = shape_reference(*delayed_pair(source, 0.1, domain), options=opts)
    t1 = time.perf_counter()
    samples = ref.sample(1000.0)
    t2 = time.perf_counter()
    return t1 - t0, t2 - t1, samples


def reference_cases(quick: bool) -> list[dict[str, Any]]:
    rows = []
    for name, model, domain in _models(quick):
        _shape_and_sample(model, (domain[0], domain[0] + 3.0))  # compile / warm caches
        shape_fast, sample_fast, fast = _shape_and_sample(model, domain)
        shape_base, sample_base, base = _shape_and_sample(Opaque(model), domain)
        diffs = {}
        for label, field in zip(SIGNALS, ("x_m", "v_m_s", "a_m_s2", "j_m_s3"), strict=True):
            a, b = getattr(fast, field), getattr(base, field)
            ref_peak = np.abs(b - (0.0625 if field == "x_m" else 0.0)).max()
            diffs[label] = float(np.abs(a - b).max() / ref_peak)
        rows.append(
            {
                "case": name,
                "duration_s": float(fast.t_s[-1]),
                "shape_s": shape_fast,
                "shape_baseline_s": shape_base,
                "sample_1khz_s": sample_fast,
                "sample_1khz_baseline_s": sample_base,
                "speedup_shape": shape_base / shape_fast,
                "speedup_sample": sample_base / sample_fast,
                "max_rel_difference": diffs,
            }
        )
    return rows


def sampled_cases() -> list[dict[str, Any]]:
    from roadlab_core.signal.sampled_displacement import SampledDisplacement

    rng = np.random.default_rng(1)
    f = rng.uniform(0.5, 25.0, 30)
    amp = 1e-3 / (f / 2.0)
    ph = rng.uniform(0, 2 * np.pi, 30)
    w = 2 * np.pi * f

    def truth(t: np.ndarray, n: int) -> np.ndarray:
        return np.cos(np.outer(t, w) + ph + n * np.pi / 2) @ (amp * w**n)

    fs = 1000.0
    t = np.arange(int(20 * fs) + 1) / fs
    inner = slice(int(0.1 * fs), -int(0.1 * fs))
    rows = []
    for noise in (0.0, 1e-6):
        x = truth(t, 0) + rng.normal(0.0, noise, t.size) if noise else truth(t, 0)
        sd = SampledDisplacement(t, x)
        fd = [x]
        for _ in range(3):
            fd.append(np.gradient(fd[-1], 1 / fs))
        for n, label in enumerate(SIGNALS):
            exact = truth(t[inner], n)
            peak = np.abs(exact).max()
            rows.append(
                {
                    "noise_m": noise,
                    "signal": label,
                    "spline_rel_error": float(np.abs(sd.displacement(t[inner], n) - exact).max() / peak),
                    "central_diff_rel_error": float(np.abs(fd[n][inner] - exact).max() / peak),
                }
            )
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--quick", action="store_true", help="segmented case on 60 s instead of 300 s")
    args = parser.parse_args()
    refs = reference_cases(args.quick)
    sampled = sampled_cases()
    if args.json:
        print(json.dumps({"references": refs, "sampled_displacement": sampled}, indent=2))
        return 0
    print("Reference shaping and 1 kHz sampling (Belgian block LF, K = 72, rear delay 0.1 s)")
    print(
        f"{'case':<17} {'D [s]':>7} {'shape s':>8} {'baseline':>9} {'x':>6} {'sample s':>9} {'baseline':>9} {'x':>6}"
        f"  max rel. difference x / v / a / jerk"
    )
    for r in refs:
        d = r["max_rel_difference"]
        print(
            f"{r['case']:<17} {r['duration_s']:7.1f} {r['shape_s']:8.2f} {r['shape_baseline_s']:9.2f} "
            f"{r['speedup_shape']:6.1f} {r['sample_1khz_s']:9.2f} {r['sample_1khz_baseline_s']:9.2f} "
            f"{r['speedup_sample']:6.1f}  " + " / ".join(f"{d[s]:.1e}" for s in SIGNALS)
        )
    print()
    print(
        "Sampled displacement at 1 kHz, 30 sinusoids 0.5-25 Hz, error / analytic peak (0.1 s from the ends)"
    )
    print(f"{'noise':>7} {'signal':>6} {'spline (deg 7 LSQ)':>19} {'central differences':>20}")
    for r in sampled:
        print(
            f"{r['noise_m'] * 1e6:5.1f}um {r['signal']:>6} {r['spline_rel_error']:19.1e} "
            f"{r['central_diff_rel_error']:20.1e}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
