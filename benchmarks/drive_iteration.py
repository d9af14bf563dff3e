"""Drive-iteration benchmark: replicate the bike's axle accelerations from a field-like target on the simulated rig.

Target ("field"): an ISO 8608 road displacement (held-out seeds, never used to choose the
settings: those were chosen on seed 7) played on an ideal rig (imperfections=false: no valve
null bias, friction or sensor noise) by the backstepping controller, which follows it to tens
of micrometres: the bike's front/rear axle accelerations of that run are the target, as an
accelerometer recording from the road would be. The lab rig is the default differential rig
with its imperfections; it does not know the road, only the target accelerations.

Per inner loop (pid, adaptive, backstepping) in the same run:
  tracking    the baseline: the rig tracks the true road displacement (what RoadLab did before
              iteration, and the best a displacement reference can do: in a lab the road
              displacement is not even known)
  iteration   identification (probe + test-level noise, 60 s each), first drive at 50 %, then
              d_{k+1} = d_k + 0.8 Z (r - y_k), at most 5 updates, stop at <= 5 % relative RMS
              error and pseudo-damage ratio (k = 5) within 0.9-1.1 on every channel
Columns: relative RMS error per channel, pseudo-damage ratio at k = 5 (range counting of the
acceleration), TRAC, and the RMS error over the baseline's (same controller, same run).

    .venv/bin/python benchmarks/drive_iteration.py [--json] [--quick] [--seed 9001]
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

CONTROLLERS = ("pid", "adaptive", "backstepping")
CHANNELS = ("axle_front_acc", "axle_rear_acc")
HELD_OUT_SEEDS = (9001, 9002)  # road seeds of the table; settings were chosen on seed 7
ROAD = ("C", 10.0)  # ISO 8608 class, speed [m/s] (36 km/h)


def field_target(seed: int, duration_s: float) -> tuple[Any, np.ndarray]:
    """The road reference and the bike's axle accelerations when an ideal rig plays it."""
    from rig_worker.controllers.presets import preset
    from rig_worker.plant.params import PlantParams
    from rig_worker.sim import simulate
    from rig_worker.sim.road_reference import road_reference
    from roadlab_core.signal.envelope import envelope_for_plant

    lab = envelope_for_plant({"double_rod": False})
    # the road uses at most 70 % of the lab rig's velocity / acceleration: room for the correction
    env = lab.with_overrides(
        max_velocity_m_s=0.7 * lab.max_velocity_m_s, max_acceleration_m_s2=0.7 * lab.max_acceleration_m_s2
    )
    ref, _ = road_reference(ROAD[0], ROAD[1], duration_s, seed, envelope=env)
    field = simulate(
        ref, PlantParams(double_rod=False, imperfections=False), preset("backstepping"), seed=seed
    )
    if field.status != "completed":
        raise RuntimeError(f"field run {field.status}: {field.reason}")
    rec = field.recording
    return ref, np.stack([rec.response_channel(c) for c in CHANNELS], axis=1)


def _scores(target: np.ndarray, response: np.ndarray) -> dict[str, Any]:
    from roadlab_core.iteration import score_channel

    s = [
        score_channel(c, target[:, i], response[:, i], 1000.0, slopes=(5.0,)) for i, c in enumerate(CHANNELS)
    ]
    return {
        "rms_error": [x.rms_error for x in s],
        "damage_ratio_k5": [x.damage_ratio["5"] for x in s],
        "trac": [x.trac for x in s],
        "rms_ratio": [x.rms_ratio for x in s],
    }


def run_case(seed: int, duration_s: float, identification_s: float) -> list[dict[str, Any]]:
    from rig_worker.controllers.presets import preset
    from rig_worker.drive_iteration import IterationSettings, SimulatedRig, run_drive_iteration
    from rig_worker.plant.params import PlantParams
    from rig_worker.sim import simulate
    from roadlab_core.signal.envelope import envelope_for_plant

    ref, target = field_target(seed, duration_s)
    plant = PlantParams(double_rod=False)
    envelope = envelope_for_plant({"double_rod": False})
    rows: list[dict[str, Any]] = []
    for name in CONTROLLERS:
        tracked = simulate(ref, plant, preset(name), seed=seed + 1)
        rec = tracked.recording
        base = _scores(target, np.stack([rec.response_channel(c) for c in CHANNELS], axis=1))
        rows.append(
            {
                "seed": seed,
                "controller": name,
                "mode": "tracking",
                "iteration": None,
                **base,
                "status": tracked.status,
            }
        )
        rig = SimulatedRig(plant, preset(name), envelope, channels=CHANNELS, seed=seed + 100)
        settings = IterationSettings(channels=CHANNELS, identification_s=identification_s, seed=seed + 200)
        t0 = time.perf_counter()
        try:
            out = run_drive_iteration(rig, target, settings)
        except Exception as exc:  # a refused or tripped run is a result of the benchmark, reported as such
            rows.append(
                {
                    "seed": seed,
                    "controller": name,
                    "mode": "iteration",
                    "iteration": None,
                    "status": f"failed: {exc}",
                }
            )
            continue
        for step in out.result.steps:
            sc = _scores(target, step.response)
            rows.append(
                {
                    "seed": seed,
                    "controller": name,
                    "mode": "iteration",
                    "iteration": step.index,
                    **sc,
                    "vs_tracking": [a / b for a, b in zip(sc["rms_error"], base["rms_error"], strict=True)],
                    "gain": step.gain,
                    "status": out.result.stop_reason if step.index == len(out.result.steps) - 1 else "",
                    "converged": out.result.converged,
                    "runs": out.runs,
                    "wall_s": time.perf_counter() - t0,
                }
            )
    return rows


def _fmt(values: list[float] | None, pattern: str) -> str:
    return "/".join(pattern.format(v) if v is not None else "-" for v in values) if values else "-"


def print_table(rows: list[dict[str, Any]]) -> None:
    head = f"{'seed':>5} {'controller':<13} {'mode':<10} {'it':>2}  {'rel RMS err f/r':>15}  {'dmg k5 f/r':>11}  {'TRAC f/r':>11}  {'err / tracking':>14}  status"
    print(head)
    print("-" * len(head))
    for r in rows:
        it = "" if r.get("iteration") is None else str(r["iteration"])
        print(
            f"{r['seed']:>5} {r['controller']:<13} {r['mode']:<10} {it:>2}  {_fmt(r.get('rms_error'), '{:.3f}'):>15}  "
            f"{_fmt(r.get('damage_ratio_k5'), '{:.2f}'):>11}  {_fmt(r.get('trac'), '{:.3f}'):>11}  "
            f"{_fmt(r.get('vs_tracking'), '{:.2f}'):>14}  {r.get('status', '')}"
        )


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--quick", action="store_true", help="one road, 20 s, 30 s identification")
    parser.add_argument(
        "--seed", type=int, action="append", help="road seed (repeatable); default the held-out seeds"
    )
    args = parser.parse_args()
    seeds = args.seed or (HELD_OUT_SEEDS[:1] if args.quick else HELD_OUT_SEEDS)
    duration, ident = (20.0, 30.0) if args.quick else (30.0, 60.0)
    rows = [row for seed in seeds for row in run_case(seed, duration, ident)]
    if args.json:
        print(
            json.dumps(
                {"road": {"class": ROAD[0], "speed_m_s": ROAD[1], "duration_s": duration}, "rows": rows}
            )
        )
    else:
        print(
            f"ISO 8608 class {ROAD[0]} at {ROAD[1] * 3.6:.0f} km/h, {duration:.0f} s; target = axle accelerations on an ideal rig"
        )
        print_table(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
