"""Robustness benchmark: every controller on held-out random rigs x road references, side by side in one run.

Held-out set (never seen by benchmarks/tune_controllers.py): `mc_rigs.heldout_rigs(N)` (seeds
from HELDOUT_SEED, the documented ranges of mc_rigs.RANGES: oil, valve gain and dynamics, delay,
friction, null bias, volumes, masses, tyres, and the plant's further imperfections where it
has them) x `mc_rigs.HELDOUT_ROADS` (ISO 8608 classes A-E, a cobblestone street (class F at
10 km/h), the Belgian block of shared/data, two sine sweeps 0.5-25 Hz and 5-40 Hz). Per
controller: median and p95 RMSE over every case and actuator (a run that did not complete
counts as infinitely bad in p95 and is left out of the median), the largest max |e|, limit
cycles (supervisor `oscillation` trips) and other trips counted, and the share of cases the
controller beats the industrial baseline (`pid-dp`) on. Then, on the default rig, the closed-loop
frequency response x / x_ref of each controller from a small-signal multisine (0.5-40 Hz:
amplitude ratio, phase, -3 dB bandwidth, peaking; plotted to a PNG) and empirical stability
margins: the valve-gain factor and the extra loop delay at which the loop first limit-cycles
(or goes unstable) on a road reference.

Held-out rigs 0-19 were looked at when the tuner's slow-corner stress rigs were chosen
(mc_rigs.corner_rigs); `--first-rig 20` runs the fresh ones.

    .venv/bin/python benchmarks/robustness.py [--rigs 20] [--first-rig 0] [--duration 15] [--json] [--png PATH]
        [--quick] [--no-response]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks import freq_response, mc_rigs  # noqa: E402
from rig_worker.controllers.presets import PRESETS  # noqa: E402
from rig_worker.plant.params import PlantParams  # noqa: E402
from rig_worker.sim.session import simulate  # noqa: E402
from roadlab_core.signal.tracking import recording_metrics  # noqa: E402

CONTROLLERS = ("pid", "pid-dp", "backstepping", "adaptive", "adaptive-identified", "adaptive-extended")
BASELINE = "pid-dp"
FR_FREQS_HZ = (0.5, 1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0)
DEFAULT_PNG = ROOT / "docs" / "img" / "closed_loop_frequency_response.png"


def _case(spec_name: str, rig: PlantParams, ref: Any) -> dict[str, Any]:
    res = simulate(ref, rig, PRESETS[spec_name], seed=11)
    m = recording_metrics(res.recording)
    names = [t["name"] for t in res.trips]
    return {
        "status": res.status,
        "trips": names,
        "limit_cycle": "oscillation" in names,
        "rmse_m": [m["front"].rmse_m, m["rear"].rmse_m],
        "max_error_m": [m["front"].max_error_m, m["rear"].max_error_m],
        "u_rms_v": [m["front"].u_rms_v, m["rear"].u_rms_v],
        "sim_s": res.simulated_s,
        "wall_s": res.wall_s,
    }


def robustness(
    controllers: tuple[str, ...],
    n_rigs: int,
    duration_s: float,
    roads: tuple[Any, ...],
    first_rig: int = 0,
) -> dict[str, Any]:
    mc_rigs.assert_disjoint()
    rigs = mc_rigs.heldout_rigs(n_rigs, first_rig)
    refs = {r[0]: mc_rigs.road(r, duration_s) for r in roads}
    cases: dict[str, list[dict[str, Any]]] = {c: [] for c in controllers}
    for k, rig in enumerate(rigs):
        for road_name, ref in refs.items():
            for c in controllers:
                row = _case(c, rig, ref)
                row.update(rig=first_rig + k, road=road_name)
                cases[c].append(row)
    summary = {}
    for c in controllers:
        rows = cases[c]
        ok = [r for r in rows if r["status"] == "completed"]
        rmse = np.array([v for r in ok for v in r["rmse_m"]])
        with_fail = np.concatenate([rmse, np.full(2 * (len(rows) - len(ok)), np.inf)])
        worst = max((v for r in ok for v in r["max_error_m"]), default=math.nan)
        summary[c] = {
            "cases": len(rows),
            "completed": len(ok),
            "median_rmse_m": float(np.median(rmse)) if rmse.size else math.nan,
            # a failed case counts as an infinite RMSE (inf when more than 5 % of the cases failed)
            "p95_rmse_m": float(np.percentile(with_fail, 95, method="higher"))
            if with_fail.size
            else math.nan,
            "max_abs_error_m": float(worst),
            "limit_cycles": sum(r["limit_cycle"] for r in rows),
            "other_trips": sum(1 for r in rows if r["trips"] and not r["limit_cycle"]),
            "unstable_numerically": sum(
                1 for r in rows if r["status"] == "unstable" and not r["limit_cycle"]
            ),
        }
    if BASELINE in cases:
        base = {(r["rig"], r["road"]): r for r in cases[BASELINE]}
        for c in controllers:
            wins = n = 0
            for r in cases[c]:
                b = base[(r["rig"], r["road"])]
                if r["status"] != "completed":
                    n += 1
                    continue
                n += 1
                mine, theirs = float(np.mean(r["rmse_m"])), float(np.mean(b["rmse_m"]))
                wins += b["status"] != "completed" or mine < theirs
            summary[c]["wins_vs_baseline"] = wins / max(n, 1)
    by_road = {
        c: {
            road_name: float(np.median([v for r in cases[c] if r["road"] == road_name and r["status"] == "completed"
                                        for v in r["rmse_m"]] or [math.nan]))
            for road_name in refs
        }
        for c in controllers
    }  # fmt: skip
    return {
        "rigs": [mc_rigs.rig_factors(r) for r in rigs],
        "roads": list(refs),
        "duration_s": duration_s,
        "summary": summary,
        "median_rmse_by_road_m": by_road,
        "cases": cases,
    }


# ---- closed-loop frequency response -------------------------------------------------------------
def frequency_response(controllers: tuple[str, ...], rig: PlantParams) -> dict[str, Any]:
    """x / x_ref per actuator at multisine lines 0.5-40 Hz (8 s window of whole periods after 1.5 s)."""
    sweep = freq_response.Sweep()
    lines = sweep.lines_hz()
    ref = freq_response.multisine(sweep)
    out: dict[str, Any] = {"freqs_hz": lines.tolist()}
    for c in controllers:
        status, hh = freq_response.measure(PRESETS[c], rig, sweep, ref)
        entry: dict[str, Any] = {"status": status}
        if hh is not None:
            mag = np.abs(hh)
            phase = np.degrees(np.unwrap(np.angle(hh), axis=1))
            entry.update(amplitude=mag.tolist(), phase_deg=phase.tolist())
            entry["bandwidth_hz"] = [_bandwidth(lines, mag[i]) for i in range(2)]
            entry["peak_ratio"] = [float(np.max(mag[i])) for i in range(2)]
            entry["table"] = {
                f"{f:g}": [
                    [float(np.interp(f, lines, mag[i])), float(np.interp(f, lines, phase[i]))]
                    for i in range(2)
                ]
                for f in FR_FREQS_HZ
            }
        out[c] = entry
    return out


def _bandwidth(freqs: np.ndarray, mag: np.ndarray) -> float | None:
    """First frequency where |x / x_ref| falls below -3 dB (linear interpolation), None if never in range."""
    lim = 10 ** (-3 / 20)
    below = np.nonzero(mag < lim)[0]
    if below.size == 0:
        return None
    j = int(below[0])
    if j == 0:
        return float(freqs[0])
    f0, f1, m0, m1 = freqs[j - 1], freqs[j], mag[j - 1], mag[j]
    return float(f0 + (lim - m0) * (f1 - f0) / (m1 - m0))


def margins(controllers: tuple[str, ...], rig: PlantParams, ref: Any) -> dict[str, Any]:
    """Empirical margins on `rig`: the valve-gain factor (bisection in 1..4, 5 steps) and the extra ticks
    of delay (0..4) at which the loop first ends unstable or limit-cycles on `ref`."""

    def stable(c: str, plant: PlantParams) -> bool:
        res = simulate(ref, plant, PRESETS[c], seed=11)
        return res.status == "completed"

    out: dict[str, Any] = {}
    for c in controllers:
        entry: dict[str, Any] = {}
        if not stable(c, rig):
            out[c] = {"gain_margin": None, "delay_margin_ticks": None, "nominal_stable": False}
            continue
        lo, hi = 1.0, 4.0
        if stable(c, dataclasses.replace(rig, valve_gain_factor=rig.valve_gain_factor * hi)):
            entry["gain_margin"] = f">{hi:g}"
        else:
            for _ in range(5):
                mid = math.sqrt(lo * hi)
                if stable(c, dataclasses.replace(rig, valve_gain_factor=rig.valve_gain_factor * mid)):
                    lo = mid
                else:
                    hi = mid
            entry["gain_margin"] = round(lo, 2)
        extra = 0
        while extra < 4 and stable(
            c, dataclasses.replace(rig, io_delay_ticks=rig.io_delay_ticks + extra + 1)
        ):
            extra += 1
        entry["delay_margin_ticks"] = extra if extra < 4 else ">=4"
        entry["nominal_stable"] = True
        out[c] = entry
    return out


def plot_png(fr: dict[str, Any], path: Path) -> None:
    """Bode magnitude and phase of each controller's front actuator (PIL; no plotting library needed)."""
    from PIL import Image, ImageDraw

    w, h, left, right, top, mid, bottom = 900, 640, 70, 170, 20, 320, 600
    img = Image.new("RGB", (w, h), "white")
    d = ImageDraw.Draw(img)
    fmin, fmax = 0.5, 40.0

    def fx(f: float) -> float:
        return left + (math.log10(f) - math.log10(fmin)) / (math.log10(fmax) - math.log10(fmin)) * (
            w - left - right
        )

    def my(db: float) -> float:  # magnitude panel -12..+6 dB
        return top + (6.0 - db) / 18.0 * (mid - 20 - top)

    def py(deg: float) -> float:  # phase panel -180..+30 deg
        return mid + 20 + (30.0 - deg) / 210.0 * (bottom - mid - 20)

    for f in (0.5, 1, 2, 5, 10, 20, 40):
        d.line([(fx(f), top), (fx(f), mid - 20)], fill=(225, 225, 225))
        d.line([(fx(f), mid + 20), (fx(f), bottom)], fill=(225, 225, 225))
        d.text((fx(f) - 8, bottom + 5), f"{f:g}", fill="black")
    for db in (-12, -9, -6, -3, 0, 3, 6):
        d.line([(left, my(db)), (w - right, my(db))], fill=(200, 200, 200) if db else (120, 120, 120))
        d.text((left - 30, my(db) - 6), f"{db:+d}", fill="black")
    for deg in (-180, -135, -90, -45, 0, 30):
        d.line([(left, py(deg)), (w - right, py(deg))], fill=(200, 200, 200) if deg else (120, 120, 120))
        d.text((left - 38, py(deg) - 6), f"{deg:+d}", fill="black")
    d.text((left, 2), "closed loop x / x_ref, front actuator, default rig: magnitude [dB]", fill="black")
    d.text((left, mid + 4), "phase [deg]", fill="black")
    d.text((w // 2 - 40, bottom + 22), "frequency [Hz]", fill="black")
    colours = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75)]
    freqs = fr["freqs_hz"]
    names = [c for c in fr if c != "freqs_hz"]
    for k, c in enumerate(names):
        col = colours[k % len(colours)]
        d.text((w - right + 10, top + 16 * k), c, fill=col)
        e = fr[c]
        if "amplitude" not in e:
            d.text((w - right + 10, top + 16 * k), f"{c} ({e['status']})", fill=col)
            continue
        mag = [20 * math.log10(max(a, 1e-6)) for a in e["amplitude"][0]]
        ph = e["phase_deg"][0]
        d.line([(fx(f), my(max(min(m, 6), -12))) for f, m in zip(freqs, mag, strict=True)], fill=col, width=2)
        d.line(
            [(fx(f), py(max(min(p, 30), -180))) for f, p in zip(freqs, ph, strict=True)], fill=col, width=2
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rigs", type=int, default=20, help="held-out random rigs")
    ap.add_argument(
        "--first-rig", type=int, default=0, help="index of the first held-out rig (20: the fresh set)"
    )
    ap.add_argument("--duration", type=float, default=15.0, help="seconds per road")
    ap.add_argument("--no-response", action="store_true", help="skip the frequency response and margins")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--png", type=Path, default=DEFAULT_PNG)
    ap.add_argument("--quick", action="store_true", help="3 rigs, 3 roads, 8 s (a smoke test)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    controllers = tuple(args.controllers.split(","))
    roads = mc_rigs.HELDOUT_ROADS
    n_rigs, duration = args.rigs, args.duration
    if args.quick:
        n_rigs, duration, roads = 3, 8.0, roads[2:3] + roads[6:8]
    t0 = time.perf_counter()
    rob = robustness(controllers, n_rigs, duration, roads, args.first_rig)
    default_rig = mc_rigs.DIFFERENTIAL
    fr: dict[str, Any] = {}
    mar: dict[str, Any] = {}
    if not args.no_response:
        fr = frequency_response(controllers, default_rig)
        mar = margins(controllers, default_rig, mc_rigs.road(mc_rigs.HELDOUT_ROADS[2], 6.0))
        plot_png(fr, args.png)
    wall = time.perf_counter() - t0
    if args.json:
        print(
            json.dumps(
                {"robustness": rob, "frequency_response": fr, "margins": mar, "wall_s": wall}, default=str
            )
        )
        return 0
    print(f"held-out: {n_rigs} random rigs (from {args.first_rig}) x {len(rob['roads'])} roads ({', '.join(rob['roads'])}), "
          f"{duration:g} s each; baseline for 'wins' = {BASELINE}")  # fmt: skip
    hdr = (f"{'controller':<20} {'cases':>5} {'done':>5} {'med RMSE mm':>11} {'p95 RMSE mm':>11} {'max|e| mm':>9} "
           f"{'LC':>4} {'trips':>5} {'wins':>5}")  # fmt: skip
    print(hdr)
    print("-" * len(hdr))
    for c, s in rob["summary"].items():
        print(f"{c:<20} {s['cases']:>5} {s['completed']:>5} {s['median_rmse_m'] * 1e3:>11.3f} "
              f"{s['p95_rmse_m'] * 1e3:>11.3f} {s['max_abs_error_m'] * 1e3:>9.3f} {s['limit_cycles']:>4} "
              f"{s['other_trips']:>5} {100 * s.get('wins_vs_baseline', math.nan):>4.0f}%")  # fmt: skip
    print("\nmedian RMSE by road [mm]:")
    print(f"{'controller':<20} " + " ".join(f"{r[:13]:>13}" for r in rob["roads"]))
    for c, by in rob["median_rmse_by_road_m"].items():
        print(f"{c:<20} " + " ".join(f"{v * 1e3:>13.3f}" for v in by.values()))
    if args.no_response:
        print(f"\nwall {wall:.0f} s")
        return 0
    print("\nclosed-loop frequency response, default rig, front actuator: |x/x_ref| / phase [deg]")
    print(f"{'controller':<20} " + " ".join(f"{f:>11g}" for f in FR_FREQS_HZ) + "   -3dB Hz  peak")
    for c in controllers:
        e = fr[c]
        if "table" not in e:
            print(f"{c:<20} {e['status']}")
            continue
        cells = " ".join(
            f"{e['table'][f'{f:g}'][0][0]:>5.2f}/{e['table'][f'{f:g}'][0][1]:>5.0f}" for f in FR_FREQS_HZ
        )
        bw = e["bandwidth_hz"][0]
        print(f"{c:<20} {cells}   {'>40' if bw is None else f'{bw:.1f}':>6}  {e['peak_ratio'][0]:.2f}")
    print(
        "\nstability margins, default rig, iso-C-30 6 s: valve-gain factor / extra delay ticks to instability"
    )
    for c, m in mar.items():
        print(f"{c:<20} gain x{m['gain_margin']}  delay +{m['delay_margin_ticks']} ticks")
    print(f"\nplot: {args.png}; wall {wall:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
