"""Damage of recordings, references and runs (computed once per settings, then stored), and campaign plans.

The numerics are roadlab_core.fatigue; this module gets the signals from the other domains'
services and stores results in `damage_results` (keyed by the subject's creation time and the
settings, so a result is never served for a different record).
"""

from __future__ import annotations

import logging
import math
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from roadlab_core.fatigue.matrix_sum import sum_range_mean
from roadlab_core.fatigue.planning import (
    DEFAULT_BEHIND_THRESHOLD,
    DEFAULT_OVER_THRESHOLD,
    plan_block,
    progress,
)
from roadlab_core.fatigue.reference_damage import reference_damage as actuator_damage
from roadlab_core.json_safe import json_safe
from roadlab_core.signal.reference import ACTUATORS
from server.campaigns import service as campaigns
from server.db import READ_ONLY_OPTION, new_session
from server.errors import BadInput, DomainError, NotFound
from server.fatigue.compute import (
    DAMAGE_RATE_HZ,
    DEFAULT_SETTINGS,
    damage_kept_of_road,
    is_default,
    recording_result,
    reference_result,
    road_duration_s,
    run_result,
)
from server.fatigue.models import DamageResult
from server.fatigue.schemas import CampaignTarget, DamageSettings, PlanRequest
from server.jobs.child import call_in_child
from server.recordings import service as recordings
from server.references import service as references
from server.reports import service as reports
from server.runs import service as runs

log = logging.getLogger(__name__)


def _stored(session: Session, subject: str, subject_id: int, key: str) -> dict[str, Any] | None:
    row = session.execute(
        select(DamageResult).where(
            DamageResult.subject == subject, DamageResult.subject_id == subject_id, DamageResult.key == key
        )
    ).scalar_one_or_none()
    return None if row is None else dict(row.result)


def _store(
    session: Session, subject: str, subject_id: int, key: str, result: dict[str, Any], store: bool = True
) -> dict[str, Any]:
    """The result as plain JSON, with `stored` saying whether it is now kept in the database."""
    clean = json_safe({**result, "stored": store})
    if store:
        session.add(DamageResult(subject=subject, subject_id=subject_id, key=key, result=clean))
        session.flush()
    return clean


# (key, result, True when it is the stored result). The key of the default settings is
# "record|<stamp>": that result lives in the record's own `damage` column, stored when the record
# was created (or on its first read), every other one in `damage_results`.
Computed = tuple[str, dict[str, Any], bool]
_RECORD = "record|"


def _key(stamp: str, settings: DamageSettings) -> str:
    return f"{_RECORD}{stamp}" if is_default(settings) else f"{stamp}|{settings.key()}"


def recording_damage(
    session: Session, recording_id: int, settings: DamageSettings, store: bool = False
) -> dict[str, Any]:
    """Every channel of a recording: cycles, pseudo-damage per k, equivalent range, range-mean matrix.

    The stored result for these settings if there is one; else computed (and stored if `store`)."""
    return store_computed(
        session, "recording", recording_id, _recording(session, recording_id, settings), store
    )


# (key, the stored result or None): the cheap look-up before a count, NotFound for a missing record
Lookup = tuple[str, dict[str, Any] | None]


def _recording_lookup(session: Session, recording_id: int, settings: DamageSettings) -> Lookup:
    rec = recordings.get_recording(session, recording_id)
    units = ";".join(f"{c.name}={c.unit}" for c in rec.channels)
    key = _key(f"{rec.created_at.isoformat()}|{units}", settings)
    if is_default(settings) and rec.damage is not None:
        return key, {"recording_id": recording_id, **rec.damage, "stored": True}
    return key, _stored(session, "recording", recording_id, key)


def _recording(session: Session, recording_id: int, settings: DamageSettings) -> Computed:
    key, hit = _recording_lookup(session, recording_id, settings)
    if hit is not None:
        return key, hit, True
    head = {"recording_id": recording_id}
    channels = recordings.load_recording_channels(session, recording_id)
    result = recording_result(((c.name, c.unit, c.samples, c.sample_rate_hz) for c in channels), settings)
    return key, {**head, **result}, False


def reference_damage(
    session: Session, reference_id: int, settings: DamageSettings, store: bool = False
) -> dict[str, Any]:
    """What the rig is asked to do (per actuator, displacement and acceleration) and the damage kept of the road."""
    return store_computed(
        session, "reference", reference_id, _reference(session, reference_id, settings), store
    )


def _reference_lookup(session: Session, reference_id: int, settings: DamageSettings) -> Lookup:
    row = references.get_reference(session, reference_id)
    key = _key(row.created_at.isoformat(), settings)
    if is_default(settings) and row.damage is not None:
        return key, {"reference_id": reference_id, **row.damage, "stored": True}
    return key, _stored(session, "reference", reference_id, key)


def _reference(session: Session, reference_id: int, settings: DamageSettings) -> Computed:
    key, hit = _reference_lookup(session, reference_id, settings)
    if hit is not None:
        return key, hit, True
    row = references.get_reference(session, reference_id)
    head = {"reference_id": reference_id}
    result = reference_result(
        references.shaped_reference(session, reference_id),
        kind=row.kind,
        options=row.options or {},
        parameters=row.parameters or {},
        usage=row.usage or {},
        settings=settings,
    )
    return key, {**head, **result}, False


def run_damage(
    session: Session, run_id: int, settings: DamageSettings, store: bool = False
) -> dict[str, Any]:
    """What the rig did (measured piston positions) against what it was asked (the commanded reference)."""
    return store_computed(session, "run", run_id, _run(session, run_id, settings), store)


def _run_lookup(session: Session, run_id: int, settings: DamageSettings) -> Lookup:
    run = runs.get_run(session, run_id)
    stored = runs.result_of(session, run_id)
    if stored is None:
        raise NotFound(f"run {run_id} has no result yet (it is {run.state})")
    key = _key(f"{run.created_at.isoformat()}|{stored.uploaded_at.isoformat()}", settings)
    if is_default(settings) and stored.damage is not None:
        return key, {"run_id": run_id, "state": run.state, **stored.damage, "stored": True}
    return key, _stored(session, "run", run_id, key)


def _run(session: Session, run_id: int, settings: DamageSettings) -> Computed:
    key, hit = _run_lookup(session, run_id, settings)
    if hit is not None:
        return key, hit, True
    head = {"run_id": run_id, "state": runs.get_run(session, run_id).state}
    _, rec = reports.run_recording(session, run_id)
    if rec.t_s.size < 2:
        raise BadInput(f"run {run_id} recorded fewer than 2 ticks: nothing to count")
    return key, {**head, **run_result(rec, settings)}, False


_COMPUTE = {"recording": _recording, "reference": _reference, "run": _run}
_LOOKUP = {"recording": _recording_lookup, "reference": _reference_lookup, "run": _run_lookup}


def stored_result(
    session: Session, subject: str, subject_id: int, settings: DamageSettings
) -> dict[str, Any] | None:
    """The stored result for these settings, None when it must be counted; NotFound (404) for a
    missing record or a run without a result, so a bad id never costs a child process."""
    return _LOOKUP[subject](session, subject_id, settings)[1]


_HEADS = {"recording": ("recording_id",), "reference": ("reference_id",), "run": ("run_id", "state")}


def compute_in_child(subject: str, subject_id: int, settings: DamageSettings) -> Computed:
    """Run in a child process (server/jobs/child.py): count on a read-only session, store nothing."""
    with new_session(read_only=True) as session:
        return _COMPUTE[subject](session, subject_id, settings)


def campaign_in_child(campaign_id: int) -> dict[str, Any]:
    """`campaign_damage` in a child process on a read-only session."""
    with new_session(read_only=True) as session:
        return campaign_damage(session, campaign_id)


def store_computed(
    session: Session, subject: str, subject_id: int, computed: Computed, store: bool
) -> dict[str, Any]:
    """The computed result, stored (in `session`'s short write) when `store` and not stored yet.

    A result at the default settings is always kept, in the record's `damage` column (its first
    read stores it); a read-only `session` (a GET) does that in a short write session of its own."""
    key, result, hit = computed
    if hit:
        return result
    if key.startswith(_RECORD):
        stored = keep_with_record(session, subject, subject_id, key, result)
        return {**result, "stored": stored}
    if store and (again := _stored(session, subject, subject_id, key)) is not None:
        return again  # stored meanwhile by another request
    return _store(session, subject, subject_id, key, result, store)


def _record_with_stamp(session: Session, subject: str, subject_id: int, key: str) -> Any:
    """The row holding the subject's `damage` column if it is still the record `key` was made for."""
    stamp = key.removeprefix(_RECORD)
    try:
        if subject == "recording":
            rec = recordings.get_recording(session, subject_id)
            units = ";".join(f"{c.name}={c.unit}" for c in rec.channels)
            return rec if f"{rec.created_at.isoformat()}|{units}" == stamp else None
        if subject == "reference":
            ref = references.get_reference(session, subject_id)
            return ref if ref.created_at.isoformat() == stamp else None
        run = runs.get_run(session, subject_id)
        res = runs.result_of(session, subject_id)
        ok = res is not None and f"{run.created_at.isoformat()}|{res.uploaded_at.isoformat()}" == stamp
        return res if ok else None
    except NotFound:
        return None  # deleted meanwhile


def keep_with_record(
    session: Session, subject: str, subject_id: int, key: str, result: dict[str, Any]
) -> bool:
    """Store a default-settings result in the record's `damage` column (unless it has one or the
    record changed meanwhile); True when the record now holds it."""
    clean = {k: v for k, v in json_safe(result).items() if k not in (*_HEADS[subject], "stored")}
    if not _read_only(session):
        row = _record_with_stamp(session, subject, subject_id, key)
        if row is not None and row.damage is None:
            row.damage = clean
            session.flush()
        return row is not None
    with new_session() as write:
        row = _record_with_stamp(write, subject, subject_id, key)
        if row is not None and row.damage is None:
            row.damage = clean
            write.commit()
        return row is not None


def _read_only(session: Session) -> bool:
    bind = session.get_bind()
    return bool(bind.get_execution_options().get(READ_ONLY_OPTION, False))


def _road_km(row: Any, road_km: float | None) -> float:
    if road_km is not None:
        return road_km
    speed = row.speed_m_s
    if not speed and row.rear_delay_s and row.envelope:
        speed = float(row.envelope.get("wheelbase_m", 0.0)) / float(row.rear_delay_s)
    if not speed or not math.isfinite(speed):
        raise BadInput(
            f"reference {row.id} has no road speed (two fits, no delay): give road_km, the km its window covers"
        )
    return float(speed) * road_duration_s(row.options or {}, float(row.duration_s)) / 1000.0


def _kept(row: Any, actuator: str, k: float) -> float:
    kept = damage_kept_of_road(row.options or {}, row.parameters or {}, row.usage or {}, actuator, k)
    if not kept > 0:
        raise BadInput(f"reference {row.id} keeps none of its road's damage at k = {k:g}: nothing to plan")
    return kept


def plan(session: Session, body: PlanRequest) -> dict[str, Any]:
    """Repetitions of a reference for "D km of this road", governing actuator, rig time, lambda^-k trade-off."""
    row = references.get_reference(session, body.reference_id)
    road_km = _road_km(row, body.road_km)
    shaped = references.shaped_reference(session, body.reference_id)
    block = actuator_damage(shaped.sample(DAMAGE_RATE_HZ), shaped.envelope.mid_stroke_m, [body.k])
    key = f"{body.k:g}"
    block_d = {a: block[a]["displacement_m"]["pseudo_damage"][key] for a in ACTUATORS}
    # the road's damage: the block's over the fraction the reference keeps of it ((scale / requested)^k
    # for a reference scaled as a whole, counted for a keep-damage or edited one)
    kept = {a: _kept(row, a, body.k) for a in ACTUATORS}
    target = {a: block_d[a] / kept[a] * body.distance_km / road_km for a in ACTUATORS}
    usage = row.usage or {}
    used = max(float(usage.get("velocity_pct", 0.0)), float(usage.get("acceleration_pct", 0.0)),
               float(usage.get("excursion_pct", 0.0)))  # fmt: skip
    p = plan_block(
        target,
        block_d,
        float(shaped.duration_s),
        body.k,
        max_amplitude_factor=100.0 / used if used > 0 else None,
        distance_km=body.distance_km,
        road_km=road_km,
    )
    return json_safe(
        {"reference_id": body.reference_id, "quantity": "actuator displacement [m]", **p.to_dict()}
    )


def set_campaign_target(session: Session, campaign_id: int, body: CampaignTarget) -> dict[str, Any]:
    campaign = campaigns.get_campaign(session, campaign_id)
    stamp = campaign.created_at.isoformat()
    for row in session.execute(
        select(DamageResult).where(
            DamageResult.subject == "campaign_target", DamageResult.subject_id == campaign_id
        )
    ).scalars():
        session.delete(row)
    session.flush()
    return _store(session, "campaign_target", campaign_id, stamp, body.model_dump())


def campaign_damage(session: Session, campaign_id: int) -> dict[str, Any]:
    """Damage accumulated per actuator and block from the completed runs (measured) against the target."""
    campaign = campaigns.get_campaign(session, campaign_id)
    target_row = _stored(session, "campaign_target", campaign_id, campaign.created_at.isoformat())
    if target_row is None:
        raise NotFound(
            f"campaign {campaign_id} has no damage target: PUT /api/campaigns/{campaign_id}/damage-target"
        )
    target = CampaignTarget(**target_row)
    key = f"{target.k:g}"
    # the runs' stored damage when the target's k is one of the stored slopes
    settings = DEFAULT_SETTINGS if target.k in DEFAULT_SETTINGS.k else DamageSettings(k=[target.k])
    blocks = sorted(campaigns.to_read(session, campaign).blocks, key=lambda b: b.position)
    completed = [r for r in runs.runs_of_campaign(session, campaign_id) if r.state == "completed"]
    out_blocks: list[dict[str, Any]] = []
    total_target = {a: 0.0 for a in ACTUATORS}
    planned_block_sum = {a: 0.0 for a in ACTUATORS}
    done_all: list[dict[str, float]] = []
    planned_reps = 0
    for blk in blocks:
        p = plan(session, PlanRequest(reference_id=blk.reference_id, distance_km=target.distance_km,
                                      road_km=target.road_km, k=target.k))  # fmt: skip
        done = []
        for run in sorted((r for r in completed if r.block_id == blk.id), key=lambda r: r.id):
            d = _run(session, run.id, settings)[1]  # (in a child: nothing is stored)
            done.append({a: d["actuators"][a]["measured_x_m"]["pseudo_damage"][key] for a in ACTUATORS})
        prog = progress(p["target"], p["block_damage"], blk.repetitions, done, target.behind_threshold,
                        target.over_threshold)  # fmt: skip
        for a in ACTUATORS:
            total_target[a] += p["target"][a]
            planned_block_sum[a] += p["block_damage"][a] * len(done)
        planned_reps += blk.repetitions
        done_all.extend(done)
        out_blocks.append(
            {
                "block_id": blk.id,
                "position": blk.position,
                "reference_id": blk.reference_id,
                "repetitions": blk.repetitions,
                "plan": p,
                "progress": prog.to_dict(),
            }
        )
    behind = any(b["progress"]["behind_plan"] for b in out_blocks)
    over = any(b["progress"]["over_testing"] for b in out_blocks)
    accumulated = {a: sum(d[a] for d in done_all) for a in ACTUATORS}
    return json_safe(
        {
            "campaign_id": campaign_id,
            "target": target.model_dump(),
            "blocks": out_blocks,
            "accumulated": accumulated,
            "fraction_of_target": {
                a: (accumulated[a] / t if t > 0 else None) for a, t in total_target.items()
            },
            "planned_so_far": planned_block_sum,
            "behind_plan": behind,
            "over_testing": over,
        }
    )


# ---- damage in the run and campaign reports ------------------------------------------------------------

Pending = list[tuple[str, int, str, dict[str, Any]]]  # default results computed in a child, to keep


def _default(session: Session, subject: str, subject_id: int, pending: Pending) -> dict[str, Any]:
    key, result, hit = _COMPUTE[subject](session, subject_id, DEFAULT_SETTINGS)
    if not hit:
        pending.append((subject, subject_id, key, result))
    return result


def record_damage_in_child(subject: str, subject_id: int) -> tuple[dict[str, Any], Pending]:
    """The default-settings damage of one record (its stored one, or counted now), in a child process."""
    pending: Pending = []
    with new_session(read_only=True) as session:
        return _default(session, subject, subject_id, pending), pending


def keep_pending(session: Session, pending: Pending) -> None:
    """Store the default results a child computed with their records (first reads of old records)."""
    for subject, subject_id, key, result in pending:
        keep_with_record(session, subject, subject_id, key, result)


def _stored_default(session: Session, subject: str, subject_id: int) -> dict[str, Any] | None:
    if subject == "run":
        res = runs.result_of(session, subject_id)
        if res is None or res.damage is None:
            return None
        return {
            "run_id": subject_id,
            "state": runs.get_run(session, subject_id).state,
            **res.damage,
            "stored": True,
        }
    row = (recordings.get_recording if subject == "recording" else references.get_reference)(
        session, subject_id
    )
    return None if row.damage is None else {f"{subject}_id": subject_id, **row.damage, "stored": True}


def default_damage(session: Session, subject: str, subject_id: int) -> dict[str, Any]:
    """The record's damage at the default settings: stored, or counted in a child and kept now."""
    if (hit := _stored_default(session, subject, subject_id)) is not None:
        return hit
    result, pending = call_in_child(record_damage_in_child, subject, subject_id, what="the damage count")
    keep_pending(session, pending)
    return {**result, "stored": True} if pending else result


def count_run_damage(run_id: int) -> None:
    """After a run's result was accepted (a background task of that request, once it is stored): its
    damage at the default settings, counted in a child process and kept with the result. A failure
    only leaves it to the first read."""
    try:
        with new_session(read_only=True) as session:
            default_damage(session, "run", run_id)
    except Exception:  # noqa: BLE001 (logged; the first read counts it again)
        log.exception("counting the damage of run %s failed; its first read counts it", run_id)


def _by_k(d: dict[str, Any], ks: list[str]) -> dict[str, float]:
    return {k: float(d["pseudo_damage"][k]) for k in ks}


def _run_or_none(session: Session, run_id: int, pending: Pending) -> dict[str, Any] | None:
    try:
        return _default(session, "run", run_id, pending)
    except DomainError:  # a result that cannot be counted (no ticks): not part of the damage done
        return None


def _block_report(
    session: Session,
    blk: Any,
    done_runs: list[Any],
    target: CampaignTarget | None,
    thresholds: tuple[float, float],
    plan_k: str,
    pending: Pending,
) -> dict[str, Any]:
    ks = [f"{k:g}" for k in DEFAULT_SETTINGS.k]
    problem = None
    try:
        ref = _default(session, "reference", blk.reference_id, pending)
        per_rep = {a: _by_k(ref["actuators"][a]["displacement_m"], ks) for a in ACTUATORS}
    except DomainError as exc:  # e.g. a reference that cannot be rebuilt: the runs still count
        problem = f"no plan for this block: {exc.detail}"
        per_rep = {a: dict.fromkeys(ks, 0.0) for a in ACTUATORS}
    road_km = None
    if problem is not None:
        block_target = {a: dict.fromkeys(ks, 0.0) for a in ACTUATORS}
    elif target is not None:
        row = references.get_reference(session, blk.reference_id)
        try:
            road_km = _road_km(row, target.road_km)
            block_target = {
                a: {k: per_rep[a][k] / _kept(row, a, float(k)) * target.distance_km / road_km for k in ks}
                for a in ACTUATORS
            }
        except DomainError as exc:  # e.g. no road speed to turn km into repetitions: the runs still count
            problem = f"no damage target for this block: {exc.detail}"
            road_km = None
            block_target = {a: dict.fromkeys(ks, 0.0) for a in ACTUATORS}
    else:  # the campaign as built: its repetitions of the reference as commanded
        block_target = {a: {k: per_rep[a][k] * blk.repetitions for k in ks} for a in ACTUATORS}
    runs_d = [
        d for d in (_run_or_none(session, r.id, pending) for r in done_runs) if d and d.get("actuators")
    ]
    channels: dict[str, Any] = {}
    for a in ACTUATORS:
        done = [_by_k(d["actuators"][a]["measured_x_m"], ks) for d in runs_d]
        prog = {k: progress({a: block_target[a][k]}, {a: per_rep[a][k]}, blk.repetitions,
                            [{a: rep[k]} for rep in done], *thresholds) for k in ks}  # fmt: skip
        channels[a] = {
            "quantity": "measured piston displacement [m] (commanded: the reference)",
            "unit": "m",
            "per_repetition_planned": per_rep[a],
            "target": block_target[a],
            "accumulated": {k: prog[k].accumulated[a] for k in ks},
            "planned_so_far": {k: prog[k].planned_so_far[a] for k in ks},
            "ratio_to_plan": {k: (prog[k].ratio[a] if done else None) for k in ks},
            "fraction_of_target": {k: prog[k].fraction_of_target[a] for k in ks},
            "behind_plan": bool(prog[plan_k].behind) if plan_k in prog else False,
            "over_testing": bool(prog[plan_k].over_testing) if plan_k in prog else False,
            "accumulated_range_mean_matrix": _matrix_sum(d["actuators"][a]["measured_x_m"] for d in runs_d),
        }
    names = sorted({n for d in runs_d for n in d.get("response", {})})
    for name in names:
        have = [d["response"][name] for d in runs_d if name in d.get("response", {})]
        channels[name] = {
            "quantity": "response (no target: the reference holds no response)",
            "unit": have[0]["unit"],
            "runs": len(have),
            "accumulated": {k: float(sum(h["pseudo_damage"][k] for h in have)) for k in ks},
            "accumulated_range_mean_matrix": _matrix_sum(have),
        }
    behind = sorted(a for a in ACTUATORS if channels[a]["behind_plan"])
    over = sorted(a for a in ACTUATORS if channels[a]["over_testing"])
    return {
        "block_id": blk.id,
        "position": blk.position,
        "reference_id": blk.reference_id,
        "repetitions": blk.repetitions,
        "completed_runs_counted": len(runs_d),
        "road_km_per_repetition": road_km,
        "channels": channels,
        "behind_plan": bool(behind),
        "behind_channels": behind,
        "over_testing": bool(over),
        "over_channels": over,
        "problem": problem,
    }


def _matrix_sum(channels: Any) -> dict[str, Any] | None:
    """The runs' range-mean matrices (stored per run) summed on one grid (roadlab_core.fatigue.matrix_sum)."""
    m = sum_range_mean([c["range_mean_matrix"] for c in channels if c.get("range_mean_matrix")],
                       DEFAULT_SETTINGS.matrix_bins)  # fmt: skip
    return None if m is None else m.to_dict()


def campaign_report_damage(session: Session, campaign_id: int) -> tuple[dict[str, Any], Pending]:
    """The `damage` section of the campaign report: per block and channel, pseudo-damage accumulated
    by the completed runs (measured) at k = 3, 5, 8, against the target (the campaign's damage target
    if one is set, else its repetitions of each reference as commanded); behind plan when the ratio
    to plan falls below the threshold at the plan's slope."""
    campaign = campaigns.get_campaign(session, campaign_id)
    row = _stored(session, "campaign_target", campaign_id, campaign.created_at.isoformat())
    target = CampaignTarget(**{k: v for k, v in row.items() if k != "stored"}) if row else None
    threshold = target.behind_threshold if target else DEFAULT_BEHIND_THRESHOLD
    over_threshold = target.over_threshold if target else DEFAULT_OVER_THRESHOLD
    plan_k = f"{target.k:g}" if target else "5"
    ks = [f"{k:g}" for k in DEFAULT_SETTINGS.k]
    blocks = sorted(campaigns.to_read(session, campaign).blocks, key=lambda b: b.position)
    completed = [r for r in runs.runs_of_campaign(session, campaign_id) if r.state == "completed"]
    pending: Pending = []
    out = [
        _block_report(
            session,
            b,
            sorted((r for r in completed if r.block_id == b.id), key=lambda r: r.id),
            target,
            (threshold, over_threshold),
            plan_k,
            pending,
        )  # fmt: skip
        for b in blocks
    ]
    totals: dict[str, Any] = {}
    for b in out:
        for name, ch in b["channels"].items():
            t = totals.setdefault(name, {"unit": ch["unit"], "accumulated": dict.fromkeys(ks, 0.0)})
            if ch.get("accumulated_range_mean_matrix"):
                t.setdefault("_matrices", []).append(ch["accumulated_range_mean_matrix"])
            for k in ks:
                t["accumulated"][k] += ch["accumulated"][k]
                if "target" in ch:
                    t.setdefault("target", dict.fromkeys(ks, 0.0))[k] += ch["target"][k]
    for t in totals.values():
        t["accumulated_range_mean_matrix"] = _matrix_sum(
            [{"range_mean_matrix": m} for m in t.pop("_matrices", [])]
        )
        if "target" in t:
            t["fraction_of_target"] = {
                k: (t["accumulated"][k] / v if v > 0 else None) for k, v in t["target"].items()
            }
    section = {
        "settings": DEFAULT_SETTINGS.model_dump(),
        "k": ks,
        "plan_k": plan_k,
        "behind_threshold": threshold,
        "target": target.model_dump() if target else None,
        "target_meaning": (
            f"{target.distance_km:g} km of each block's road"
            if target
            else "each block's repetitions of its reference as commanded (no damage target set: "
            f"PUT /api/campaigns/{campaign_id}/damage-target)"
        ),  # fmt: skip
        "blocks": out,
        "channels": totals,
        "behind_plan": any(b["behind_plan"] for b in out),
        "over_threshold": over_threshold,
        "over_testing": any(b["over_testing"] for b in out),
        "matrix_note": "accumulated_range_mean_matrix: the completed runs' measured range-mean matrices summed, "
        "each cell re-binned by its centre onto one grid (docs/fatigue.md)",
        "unit": "pseudo-damage sum n S^k, S = cycle range in the channel's SI unit, C = 1",
    }
    return json_safe(section), pending


def campaign_report_damage_in_child(campaign_id: int) -> tuple[dict[str, Any], Pending]:
    with new_session(read_only=True) as session:
        return campaign_report_damage(session, campaign_id)
