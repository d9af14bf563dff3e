"""Fatigue benchmark: rainflow counting speed, and the damage a rig reference keeps of its road.

Counting: one hour of a 1 kHz channel (the Belgian-block LF acceleration, resampled from
256 Hz to 1 kHz and repeated 12 times: 3.6 M samples of real road content), counted by
`roadlab_core.fatigue.count_cycles` (validation, class grid, result object) and, in the same
run, by the libraries called directly: rfcnt.rfc with the same classes (the baseline) and the
pure-Python `rainflow` library (ASTM, unclassed) for scale. Best of --repeat runs.

Damage kept: references shaped for the default rig (RigEnvelope(); its limits are printed)
  global     today's shaping: the whole reference scaled to the velocity/acceleration limit
             (shape_reference with scale_to_velocity/acceleration/fit); keeps scale^k
  keep-dmg   roadlab_core.fatigue.reference_damage.shape_keeping_damage: fit_to_capacity on
             the reference's 1 kHz samples (only content beyond the capacity attenuated),
             then shaped again by shape_reference from those samples so the same checks pass
  edited     either reference then fatigue-edited (roadlab_core.fatigue.damage_options.shape_for_damage,
             edit_keep 0.95, 1 s windows, 0.1 s splice fades): time saved and damage kept of the road
             (--editing prints only this table)
Damage kept = pseudo-damage (sum n S^k, displacement ranges) of the final reference over that
of the same reference at scale 1 (the road as the rig should play it, with the same fades),
per actuator; the table shows the worse actuator. Cases: the Belgian-block file (harmonic fits
K = 72, 0.5-25 Hz, of three 10 s windows; rear delay = wheelbase / 20 km/h) and ISO 8608 roads
(class A-D, 60 s at 20 and 50 km/h).

    .venv/bin/python benchmarks/fatigue.py [--json] [--quick] [--repeat 3] [--editing]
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
if not BELGIAN.exists():  # a git worktree beside the main checkout
    BELGIAN = Path("/work/shared/data/belgian-block-rpc3/belgian_block_20kph_pass02.rsp")
SLOPES = (3.0, 5.0, 8.0)
RATE_HZ = 1000.0


def _lf() -> tuple[np.ndarray, float]:
    from server.recordings.readers import read_recording

    rec = read_recording(BELGIAN, BELGIAN.name)
    ch = next(c for c in rec.channels if "LF" in c.name)
    return np.asarray(ch.samples, dtype=float), float(ch.sample_rate_hz)


# ---- counting speed --------------------------------------------------------------------------------


def counting_cases(repeat: int, quick: bool) -> list[dict[str, Any]]:
    import rainflow
    import rfcnt
    from scipy import signal

    from roadlab_core.fatigue import CountSettings, count_cycles

    a, fs = _lf()
    one = signal.resample_poly(a, 125, 32)  # 256 Hz -> 1 kHz
    reps = 1 if quick else int(np.ceil(3600.0 * RATE_HZ / one.size))
    x = np.tile(one, reps)[: int((300.0 if quick else 3600.0) * RATE_HZ)]
    rows = []
    for method, residue in (("astm", "half"), ("four-point", "repeated")):
        settings = CountSettings(method=method, residue=residue)  # type: ignore[arg-type]
        ours, res = _best(lambda s=settings: count_cycles(x, s), repeat)
        c = res.classes
        rm = rfcnt.ResidualMethod.HALFCYCLES if residue == "half" else rfcnt.ResidualMethod.REPEATED

        def direct(c: Any = c, rm: Any = rm, astm: bool = method == "astm") -> Any:
            return rfcnt.rfc(x, class_width=c.width, class_count=c.count, class_offset=c.offset,
                             hysteresis=c.width, residual_method=rm, use_ASTM=astm,
                             spread_damage=rfcnt.SDMethod.NONE)  # fmt: skip

        base, raw = _best(direct, repeat)
        same = bool(np.isclose(raw["rp"][:, 1].sum(), res.cycles + raw["rp"][0, 1]))
        rows.append(
            {
                "method": method,
                "residue": residue,
                "samples": int(x.size),
                "duration_s": x.size / RATE_HZ,
                "roadlab_s": ours,
                "rfcnt_direct_s": base,
                "overhead_pct": 100.0 * (ours / base - 1.0),
                "msamples_per_s": x.size / ours / 1e6,
                "cycles": res.cycles,
                "same_count_as_direct": same,
            }
        )
    t0 = time.perf_counter()
    n_lib = sum(n for r, _m, n, _i, _j in rainflow.extract_cycles(x) if r > 0)
    lib_s = time.perf_counter() - t0
    rows.append(
        {
            "method": "astm (rainflow library, unclassed, pure Python)",
            "residue": "half",
            "samples": int(x.size),
            "duration_s": x.size / RATE_HZ,
            "roadlab_s": None,
            "rfcnt_direct_s": None,
            "library_s": lib_s,
            "msamples_per_s": x.size / lib_s / 1e6,
            "cycles": float(n_lib),
        }
    )
    return rows


def _best(fn: Any, repeat: int) -> tuple[float, Any]:
    best, out = np.inf, None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return float(best), out


# ---- damage kept ------------------------------------------------------------------------------------


def _belgian_sources(quick: bool) -> list[tuple[str, Any, tuple[float, float]]]:
    from roadlab_core.signal.harmonic_fit import fit_estimated
    from roadlab_core.signal.preprocess import preprocess

    a, fs = _lf()
    windows = [(100.0, 110.0)] if quick else [(20.0, 30.0), (100.0, 110.0), (200.0, 210.0)]
    out = []
    for lo, hi in windows:
        win = preprocess(a, fs, start_s=lo, end_s=hi)
        series = fit_estimated(win.time_s, win.samples, 72, band_hz=(0.5, 25.0)).series
        out.append((f"Belgian block LF {lo:.0f}-{hi:.0f} s", series, (lo, hi)))
    return out


def _iso_sources(quick: bool) -> list[tuple[str, Any, tuple[float, float]]]:
    from roadlab_core.signal.road_profile import iso8608_profile
    from roadlab_core.signal.sampled_displacement import SampledDisplacement

    out = []
    classes = ("B", "D") if quick else ("A", "B", "C", "D")
    for speed_kmh in (20.0, 50.0):
        v = speed_kmh / 3.6
        duration = 60.0
        for cls in classes:
            d, z = iso8608_profile(cls, v * (duration + 2.0), 0.02, seed=8608)
            t = np.arange(int((duration + 1.0) * RATE_HZ)) / RATE_HZ
            x = np.interp(v * t, d, z)
            src = SampledDisplacement(t, x)
            out.append((f"ISO 8608 {cls}, {speed_kmh:.0f} km/h", src, (0.0, duration)))
    return out


def damage_cases(quick: bool) -> list[dict[str, Any]]:
    from roadlab_core.fatigue.reference_damage import scaled_damage_kept, shape_keeping_damage
    from roadlab_core.signal.envelope import RigEnvelope
    from roadlab_core.signal.reference import ShapingOptions, delayed_pair

    env = RigEnvelope()
    fit_stroke = ShapingOptions(scale_to_fit=True)  # both modes may scale for the stroke (global does)
    rows = []
    for name, source, domain in _belgian_sources(quick) + _iso_sources(quick):
        speed = 20.0 / 3.6 if "Belgian" in name or "20 km/h" in name else 50.0 / 3.6
        t0 = time.perf_counter()
        kept = shape_keeping_damage(*delayed_pair(source, env.rear_delay_s(speed), domain), env, fit_stroke)
        seconds = time.perf_counter() - t0
        usage = kept.reference.usage
        worst = {k: min(kept.damage_kept[a][k] for a in kept.damage_kept) for k in kept.damage_kept["front"]}
        rows.append(
            {
                "case": name,
                "duration_s": float(kept.t_s[-1]),
                "peak_velocity_needed_m_s": float(
                    max(c.peak_velocity_m_s[0] for c in kept.capacity.channels)
                ),
                "global_scale": kept.global_scale,
                "global_damage_kept": scaled_damage_kept(kept.global_scale, 1.0, SLOPES),
                "keep_damage_damage_kept": worst,
                "keep_damage_split_hz": [c.split_hz for c in kept.capacity.channels],
                "keep_damage_final_scale": kept.reference.scale,
                "keep_damage_max_deviation_mm": 1e3 * max(kept.max_deviation_m.values()),
                "keep_damage_velocity_pct": usage.velocity_pct if usage else None,
                "seconds": seconds,
            }
        )
    return rows


def editing_cases(quick: bool) -> list[dict[str, Any]]:
    """Fatigue editing (keep 95 %) of the global and keep-damage references: time saved, damage kept."""
    from roadlab_core.fatigue.damage_options import DamageOptions, shape_for_damage
    from roadlab_core.signal.envelope import RigEnvelope
    from roadlab_core.signal.reference import ShapingOptions, delayed_pair

    env = RigEnvelope()
    modes = {
        "global": ShapingOptions(scale_to_fit=True, scale_to_velocity=True, scale_to_acceleration=True),
        "keep_damage": ShapingOptions(scale_to_fit=True),
    }
    rows = []
    for name, source, domain in _belgian_sources(quick) + _iso_sources(quick)[:2]:
        speed = 20.0 / 3.6 if "Belgian" in name or "20 km/h" in name else 50.0 / 3.6
        pair = delayed_pair(source, env.rear_delay_s(speed), domain)
        for mode, opt in modes.items():
            t0 = time.perf_counter()
            res = shape_for_damage(*pair, env, opt, DamageOptions(mode="keep_damage" if mode == "keep_damage"
                                                                   else "scale", edit_keep=0.95))  # fmt: skip
            ed = res.report["editing"]
            rows.append(
                {
                    "case": name,
                    "mode": mode,
                    "source_s": ed["source_duration_s"],
                    "edited_s": ed["edited_duration_s"],
                    "time_saved_pct": ed["time_saved_pct"],
                    "splices": len(ed["splices_s"]),
                    "reshape_scale": ed["reshape_scale"],
                    "damage_kept_of_road": res.report["worst_damage_kept"],
                    "seconds": time.perf_counter() - t0,
                }
            )
    return rows


def _print_editing(rows: list[dict[str, Any]]) -> None:
    print(
        "Fatigue editing (keep >= 95 % of every actuator's damage), damage kept of the road, worse actuator"
    )
    print(f"{'case':<30} {'mode':<12} {'source s':>8} {'edited s':>8} {'saved %':>7} {'splices':>7} "
          f"{'rescale':>7} | {'k=3':>8} {'k=5':>8} {'k=8':>8}")  # fmt: skip
    for r in rows:
        d = r["damage_kept_of_road"]
        print(
            f"{r['case']:<30} {r['mode']:<12} {r['source_s']:8.2f} {r['edited_s']:8.2f} {r['time_saved_pct']:7.1f} "
            f"{r['splices']:7d} {r['reshape_scale']:7.3f} | {_pct(d['3'])} {_pct(d['5'])} {_pct(d['8'])}"
        )


def _pct(v: float) -> str:
    p = 100.0 * v
    return f"{p:8.3g}" if p >= 0.001 else f"{p:8.1e}"


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--quick", action="store_true", help="5 minutes of signal, fewer cases (smoke test)")
    parser.add_argument("--repeat", type=int, default=3, help="timing repetitions, best kept")
    parser.add_argument("--editing", action="store_true", help="only the fatigue-editing table")
    args = parser.parse_args()
    if args.editing:
        editing = editing_cases(args.quick)
        if args.json:
            print(json.dumps({"editing": editing}, indent=2))
        else:
            _print_editing(editing)
        return 0
    counting = counting_cases(args.repeat, args.quick)
    damage = damage_cases(args.quick)
    if args.json:
        print(json.dumps({"counting": counting, "damage_kept": damage}, indent=2))
        return 0
    n = counting[0]["samples"]
    print(
        f"Rainflow counting, {n / 1e6:.1f} M samples ({n / RATE_HZ / 3600:.2f} h at 1 kHz, Belgian block LF), best of {args.repeat}"
    )
    print(
        f"{'method':<48} {'residue':>9} {'RoadLab s':>10} {'rfcnt s':>9} {'overhead':>9} {'Msamp/s':>8} {'cycles':>10}"
    )
    for r in counting:
        ours = "" if r["roadlab_s"] is None else f"{r['roadlab_s']:10.3f}"
        base = f"{r['rfcnt_direct_s']:9.3f}" if r["rfcnt_direct_s"] is not None else f"{r['library_s']:9.3f}"
        over = f"{r['overhead_pct']:8.1f}%" if "overhead_pct" in r else ""
        print(
            f"{r['method']:<48} {r['residue']:>9} {ours:>10} {base:>9} {over:>9} {r['msamples_per_s']:8.2f} {r['cycles']:10.1f}"
        )
    print()
    from roadlab_core.signal.envelope import RigEnvelope

    env = RigEnvelope()
    print(
        f"Damage kept of the road by the rig reference (default rig: {env.max_velocity_m_s:.3g} m/s, "
        f"{env.max_acceleration_m_s2:.3g} m/s^2), worse actuator, % of pseudo-damage"
    )
    print(
        f"{'case':<30} {'v need':>7} {'scale':>6} | {'global k=3':>10} {'k=5':>8} {'k=8':>8} | {'keep k=3':>8} {'k=5':>8} {'k=8':>8} {'dev mm':>7} {'v %':>5}"
    )
    for r in damage:
        g, kd = r["global_damage_kept"], r["keep_damage_damage_kept"]
        print(
            f"{r['case']:<30} {r['peak_velocity_needed_m_s']:7.3f} {r['global_scale']:6.3f} | "
            f"{_pct(g['3']):>10} {_pct(g['5'])} {_pct(g['8'])} | {_pct(kd['3'])} {_pct(kd['5'])} {_pct(kd['8'])} "
            f"{r['keep_damage_max_deviation_mm']:7.2f} {r['keep_damage_velocity_pct'] or 0:5.0f}"
        )
    print()
    _print_editing(editing_cases(args.quick))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
