"""A campaign's report from its runs' summaries: per-run metrics, drift across the campaign, totals.

Pure functions. Drift is the least-squares slope of a metric against the run's position among
the campaign's completed runs (execution order), scaled to "per 100 runs", in the metric's
unit: a rising RMSE or a wandering adaptive estimate is an early warning of rig wear or of
oil temperature effects.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from datetime import datetime
from typing import Any

import numpy as np

from roadlab_core.wire.run_recording import ACTUATORS

DRIFT_METRICS = ("rmse_m", "max_error_m", "std_error_m", "u_rms_v", "relative_rmse")
DRIFT_PER_RUNS = 100  # slopes are reported per this many runs


@dataclass(frozen=True)
class RunSummary:
    run_id: int
    block_position: int | None
    repetition: int | None
    attempt: int
    state: str
    terminal_reason: str | None
    started_at: datetime | None
    finished_at: datetime | None
    summary: dict[str, Any] | None  # RunResult.summary, None without an upload


def drift_slope(values: list[float | None]) -> dict[str, Any]:
    """Least-squares slope per 100 runs of `values` (in run order; None entries are skipped)."""
    pairs = [(i, v) for i, v in enumerate(values) if v is not None and np.isfinite(v)]
    out: dict[str, Any] = {
        "n_runs": len(pairs),
        "slope_per_100_runs": None,
        "first": None,
        "last": None,
        "mean": None,
    }
    if not pairs:
        return out
    x = np.array([p[0] for p in pairs], dtype=float)
    y = np.array([p[1] for p in pairs], dtype=float)
    out.update(first=float(y[0]), last=float(y[-1]), mean=float(y.mean()))
    if len(pairs) >= 2 and np.ptp(x) > 0:
        out["slope_per_100_runs"] = float(np.polyfit(x, y, 1)[0] * DRIFT_PER_RUNS)
    return out


def _run_row(s: RunSummary) -> dict[str, Any]:
    wall = (s.finished_at - s.started_at).total_seconds() if s.started_at and s.finished_at else None
    summary = s.summary or {}
    return {
        "run_id": s.run_id,
        "block_position": s.block_position,
        "repetition": s.repetition,
        "attempt": s.attempt,
        "state": s.state,
        "terminal_reason": s.terminal_reason,
        "started_at": s.started_at.isoformat() if s.started_at else None,
        "finished_at": s.finished_at.isoformat() if s.finished_at else None,
        "wall_time_s": wall,
        "recorded_s": summary.get("duration_s"),
        "table3": summary.get("table3"),
        "final_estimates": summary.get("final_estimates"),
        "safety_trips": summary.get("safety_trips", []),
    }


def _drift(completed: list[dict[str, Any]]) -> dict[str, Any]:
    tracking: dict[str, Any] = {}
    estimates: dict[str, Any] = {}
    for act in ACTUATORS:
        tracking[act] = {
            m: drift_slope([((r["table3"] or {}).get(act) or {}).get(m) for r in completed])
            for m in DRIFT_METRICS
        }
        names = sorted({n for r in completed for n in ((r["final_estimates"] or {}).get(act) or {})})
        estimates[act] = {
            n: drift_slope([((r["final_estimates"] or {}).get(act) or {}).get(n) for r in completed])
            for n in names
        }
    return {"per_runs": DRIFT_PER_RUNS, "tracking": tracking, "estimates": estimates}


def build_campaign_report(runs: list[RunSummary]) -> dict[str, Any]:
    """Blocks with their repetitions, drift over completed runs, totals. `runs` in creation order."""
    rows = [_run_row(s) for s in runs]
    completed = [r for r in rows if r["state"] == "completed"]
    blocks: dict[int, dict[str, Any]] = {}
    for r in rows:
        if r["block_position"] is None:
            continue
        block = blocks.setdefault(r["block_position"], {"position": r["block_position"], "runs": []})
        block["runs"].append(
            {k: r[k] for k in ("run_id", "repetition", "attempt", "state", "table3", "final_estimates")}
        )
    for block in blocks.values():
        done = [r for r in block["runs"] if r["state"] == "completed"]
        block["completed"] = len(done)
        block["drift"] = _drift(done)["tracking"]
    wall = [r["wall_time_s"] for r in rows if r["wall_time_s"] is not None]
    recorded = [r["recorded_s"] for r in rows if r["recorded_s"] is not None]
    return {
        "runs": rows,
        "blocks": [blocks[k] for k in sorted(blocks)],
        "drift": _drift(completed),
        "totals": {
            "runs": len(rows),
            "by_state": dict(Counter(r["state"] for r in rows)),
            "run_time_s": float(sum(wall)),
            "rig_hours": float(sum(wall)) / 3600.0,
            "recorded_s": float(sum(recorded)),
            "safety_trips": int(sum(len(r["safety_trips"]) for r in rows)),
        },
    }
