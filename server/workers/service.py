"""Worker protocol logic: register, claim (lease), start, release, heartbeat, fenced result upload."""

from __future__ import annotations

import secrets
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import TYPE_CHECKING

from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session
from sqlalchemy.orm.exc import ObjectDeletedError, StaleDataError

from roadlab_core.json_safe import json_safe
from roadlab_core.loop_rate import LOOP_RATE_HZ
from server.auth.principal import Principal
from server.config import get_settings
from server.db import transaction, utcnow
from server.errors import Conflict, Forbidden, LeaseLost, NotFound
from server.rigs import service as rigs
from server.rigs.schemas import RigCreate, RigUtilisation
from server.runs import service as runs
from server.runs.models import ACTIVE_STATES, Run
from server.runs.schemas import ControllerSpec, RunProgress, RunRead
from server.workers import repository
from server.workers.models import Worker
from server.workers.result_prep import Prepared, digest_of, prepare_result
from server.workers.schemas import (
    ClaimResponse,
    HeartbeatResponse,
    ResultAccepted,
    ResultMeta,
    WorkerRegister,
    WorkerRegistered,
)

if TYPE_CHECKING:
    from server.rigs.models import Rig

REFERENCE_RATE_HZ = int(LOOP_RATE_HZ)  # the worker downloads the reference at its loop rate [Hz]
RECENT_WORKER_S = 60.0  # a worker seen within this time counts as present [s]


def _lease_until(now: datetime) -> datetime:
    return now + timedelta(seconds=get_settings().lease_seconds)


def register(session: Session, body: WorkerRegister) -> WorkerRegistered:
    """A worker for `rig_name`; an unknown simulated rig is created with default geometry and plant."""
    name = body.rig_name.strip()
    rig = rigs.rig_by_name(session, name)
    if rig is None:
        if body.rig_kind != "sim":
            raise NotFound(
                f"udp rig {name!r} does not exist; create it with POST /api/rigs (kind udp, link_address)"
            )
        try:
            with session.begin_nested():  # another worker may be creating the same rig right now
                rig = rigs.create_rig(
                    session,
                    RigCreate.model_validate(
                        {"name": name, "kind": "sim", "description": "created by a worker"}
                    ),
                )
        except (IntegrityError, Conflict):
            rig = rigs.rig_by_name(session, name)
            if rig is None:
                raise
    if rig.kind != body.rig_kind:
        raise Conflict(f"rig {name!r} is a {rig.kind} rig; this worker serves {body.rig_kind}")
    now = utcnow()
    worker = Worker(
        rig_id=rig.id,
        hostname=body.hostname,
        pid=body.pid,
        software_version=body.software_version,
        registered_at=now,
        last_seen_at=now,
    )
    repository.add(session, worker)
    settings = get_settings()
    return WorkerRegistered(
        worker_id=worker.id,
        rig_id=rig.id,
        rig=rigs.to_read(session, rig),
        lease_seconds=settings.lease_seconds,
        heartbeat_interval_s=settings.heartbeat_interval_s,
    )


def check_rig_name(actor: Principal, rig_name: str) -> None:
    """A worker token acts only for the rig it is bound to."""
    if actor.rig_name is None or rig_name.strip() != actor.rig_name:
        raise Forbidden(f"this worker token is for rig {actor.rig_name!r}, not {rig_name.strip()!r}")


def check_worker(session: Session, actor: Principal, worker_id: int) -> None:
    """`worker_id` is registered for the token's rig (404 when it is not registered at all)."""
    worker = _worker(session, worker_id)
    check_rig_name(actor, rigs.get_rig(session, worker.rig_id).name)


def check_run(session: Session, actor: Principal, run_id: int) -> None:
    """The run is on the token's rig: a worker never touches another rig's runs."""
    run = runs.get_run(session, run_id)
    check_rig_name(actor, rigs.get_rig(session, run.rig_id).name)


def _worker(session: Session, worker_id: int) -> Worker:
    worker = repository.get(session, worker_id)
    if worker is None:
        raise NotFound(f"worker {worker_id} is not registered (register again)")
    return worker


def claim(session: Session, worker_id: int) -> ClaimResponse | None:
    """Lease the next run of the worker's rig, or None when there is nothing to do."""
    worker = _worker(session, worker_id)
    rig = rigs.get_rig(session, worker.rig_id)
    now = utcnow()
    worker.last_seen_at = now
    runs.reap_expired_leases(session, now)
    token = secrets.token_hex(16)
    expires = _lease_until(now)
    run_id = runs.claim_next_run(
        session, rig, worker_id=worker.id, lease_token=token, now=now, lease_expires_at=expires
    )
    if run_id is None:
        return None
    gone = Conflict(
        f"run {run_id} was deleted while this worker claimed it; nothing was claimed, claim again"
    )
    try:
        run = runs.get_run(session, run_id)
        run.worker_software_version = worker.software_version
        session.flush()
    except (NotFound, StaleDataError, ObjectDeletedError):
        raise gone from None  # the request's transaction rolls back: the claim is undone
    return ClaimResponse(
        run=runs.to_read(run, result=False),
        lease_token=token,
        lease_expires_at=expires,
        reference_samples_url=f"/api/references/{run.reference_id}/samples?rate={REFERENCE_RATE_HZ}&format=npz",
        controller=ControllerSpec(kind=run.controller_kind, gains=run.gains),  # type: ignore[arg-type]
        limits=run.limits,  # type: ignore[arg-type]
        geometry=rig.geometry,
        plant=rig.plant if rig.kind == "sim" else None,
        imperfections=rig.imperfections if rig.kind == "sim" else None,
    )


def fenced_run(session: Session, run_id: int, lease_token: str, now: datetime) -> Run:
    """The run, row-locked, if `lease_token` is its current, unexpired lease; else LeaseLost (409)."""
    run = runs.get_run(session, run_id, for_update=True)
    check_lease(run, lease_token, now)
    return run


def check_lease(run: Run, lease_token: str, now: datetime) -> None:
    run_id = run.id
    # compare bytes: compare_digest refuses non-ASCII str, and a token is client input
    if run.lease_token is None or not secrets.compare_digest(
        run.lease_token.encode(), lease_token.encode("utf-8", "surrogatepass")
    ):
        raise LeaseLost(f"run {run_id}: lease token does not match the run's current lease")
    if run.state not in ACTIVE_STATES:
        why = f" ({run.terminal_reason})" if run.terminal_reason else ""
        raise LeaseLost(f"run {run_id} is {run.state}{why}; the lease is gone")
    if run.lease_expires_at is None or run.lease_expires_at <= now:
        raise LeaseLost(f"run {run_id}: lease expired at {run.lease_expires_at}")


def start(session: Session, run_id: int, lease_token: str) -> RunRead:
    now = utcnow()
    run = fenced_run(session, run_id, lease_token, now)
    if run.state == "claimed":
        runs.transition(run, "running", now)
    run.lease_expires_at = _lease_until(now)
    run.heartbeat_at = now
    session.flush()
    return runs.to_read(run, result=False)


RELEASED_AFTER_ABORT_REASON = "aborted by operator (the worker released the run before it started)"


def release(session: Session, run_id: int, lease_token: str) -> RunRead:
    """Hand a claimed run that never started back to the queue; fenced like start and heartbeat.

    Not an attempt: `attempt` stays, no retry row is made, and the run keeps its place in the
    queue (creation time). A run the operator asked to abort ends `aborted` instead of going
    back. A run that already started is 409: the rig moved, so it must fade out and upload.
    """
    now = utcnow()
    run = fenced_run(session, run_id, lease_token, now)
    if run.state != "claimed":
        raise Conflict(
            f"run {run_id} is {run.state}: only a claimed run that never started can be released "
            "(fade out and upload the result instead)"
        )
    if run.abort_requested:
        runs.transition(run, "aborted", now, RELEASED_AFTER_ABORT_REASON)
        session.flush()
        runs.after_terminal(session, run, now)
        return runs.to_read(run, result=False)
    runs.transition(run, "queued", now)
    session.flush()
    return runs.to_read(run, result=False)


def heartbeat(
    session: Session, run_id: int, lease_token: str, progress: RunProgress | None
) -> HeartbeatResponse:
    now = utcnow()
    run = fenced_run(session, run_id, lease_token, now)
    assert run.lease_expires_at is not None  # fenced_run refuses a run without one
    # never shortens the lease: one held while a large result is prepared (hold_lease_for_upload)
    run.lease_expires_at = max(run.lease_expires_at, _lease_until(now))
    run.heartbeat_at = now
    if progress is not None:
        run.progress = json_safe(progress.model_dump())
    if run.worker_id is not None:
        worker = repository.get(session, run.worker_id)
        if worker is not None:
            worker.last_seen_at = now
    session.flush()
    return HeartbeatResponse(lease_expires_at=run.lease_expires_at, abort_requested=run.abort_requested)


@dataclass(frozen=True)
class Upload:
    """A result upload as received: parsed meta and the raw recording bytes."""

    meta: ResultMeta
    recording: bytes


def _duplicate_or_conflict(session: Session, run: Run, upload: Upload, digest: str) -> ResultAccepted | None:
    """The stored outcome when this exact upload (lease token, content, status) was accepted
    already; LeaseLost when another result was; None when the run has none yet."""
    existing = runs.result_of(session, run.id)
    if existing is None:
        return None
    same = existing.lease_token == upload.meta.lease_token and existing.recording_sha256 == digest
    if same and existing.status == upload.meta.status:
        return ResultAccepted(
            run_id=run.id, state=run.state, recording_bytes=existing.recording_bytes, duplicate=True
        )
    raise LeaseLost(f"run {run.id} already has an accepted result; this upload was not stored")


def _check_can_end(run: Run, upload: Upload) -> None:
    if upload.meta.status == "completed" and run.state != "running":
        raise Conflict(f"run {run.id} is {run.state}: a run that never started cannot be completed")


def hold_lease_for_upload(run_id: int, upload: Upload, digest: str) -> ResultAccepted | None:
    """Before a large upload is prepared in a child process (seconds on a loaded machine): in a
    short transaction of its own, check the lease as the upload arrives and extend it by the
    child's time limit, so the reaper does not interrupt (and retry) a run whose result is being
    prepared because heartbeats were slow meanwhile. The stored outcome for a duplicate upload."""
    now = utcnow()
    with transaction() as session:
        run = runs.get_run(session, run_id, for_update=True)
        if (duplicate := _duplicate_or_conflict(session, run, upload, digest)) is not None:
            return duplicate
        check_lease(run, upload.meta.lease_token, now)
        _check_can_end(run, upload)
        held = now + timedelta(seconds=get_settings().lease_seconds + get_settings().job_timeout_s)
        run.lease_expires_at = max(run.lease_expires_at or held, held)
    return None


def end_lease_hold(run_id: int, lease_token: str) -> None:
    """The prepared upload was refused: back to an ordinary lease (from now) if it is still held."""
    now = utcnow()
    with transaction() as session:
        run = runs.get_run(session, run_id, for_update=True)
        try:
            check_lease(run, lease_token, now)
        except LeaseLost:
            return
        if runs.result_of(session, run_id) is None:
            run.lease_expires_at = _lease_until(now)


def submit_result(
    session: Session, run_id: int, upload: Upload, prepared: Prepared | None = None
) -> ResultAccepted:
    """Store the recording, events and report and end the run, all in this transaction.

    Fenced by the lease (token, expiry, state). Re-sending an upload that was already accepted
    with the same token returns the stored outcome (idempotent); anything else after the run
    ended is 409 and writes nothing. `prepared`: the upload already parsed (in a child process).
    """
    # All the number crunching before the first statement: on SQLite the transaction holds the
    # database write lock from its first statement, and heartbeats and claims must not wait.
    # (The damage is counted after the answer, in a child process: `count_run_damage`.)
    digest = digest_of(upload.recording)
    if prepared is None:
        prepared = prepare_result(upload.recording, upload.meta)
    stored = upload.recording if prepared.stored is None else prepared.stored

    now = utcnow()
    run = runs.get_run(session, run_id, for_update=True)  # serialises concurrent uploads of one run
    if (duplicate := _duplicate_or_conflict(session, run, upload, digest)) is not None:
        return duplicate
    check_lease(run, upload.meta.lease_token, now)
    _check_can_end(run, upload)
    runs.add_result(
        session,
        run_id=run.id,
        status=upload.meta.status,
        reason=upload.meta.reason,
        lease_token=upload.meta.lease_token,
        safety_events=json_safe([e.model_dump() for e in upload.meta.safety_events]),
        live_metrics=json_safe(upload.meta.live_metrics),
        recording_npz=stored,
        recording_bytes=len(stored),
        recording_sha256=digest,
        report=prepared.report,
        summary=prepared.summary,
        uploaded_at=now,
    )
    reason = upload.meta.reason
    if upload.meta.status == "aborted" and not reason:
        reason = "aborted by operator" if run.abort_requested else "aborted by the worker"
    elif upload.meta.status == "failed" and not reason:
        reason = "failed (the worker gave no reason)"
    if upload.meta.status == "completed":
        run.progress = {**(run.progress or {}), "fraction": 1.0, "eta_s": 0.0}
    runs.transition(run, upload.meta.status, now, reason)
    session.flush()
    runs.after_terminal(session, run, now)
    return ResultAccepted(run_id=run.id, state=run.state, recording_bytes=len(stored), duplicate=False)


def rig_utilisations(session: Session, rig_list: Sequence[Rig]) -> dict[int, RigUtilisation]:
    """Busy/idle, current and queued runs, workers seen recently, run hours of each rig, by rig id
    (the rigs' utilisation source); a fixed number of queries however many rigs a page holds."""
    rig_ids = [rig.id for rig in rig_list]
    activities = runs.rig_activities(session, rig_ids)
    seen = repository.seen_since(session, rig_ids, utcnow() - timedelta(seconds=RECENT_WORKER_S))
    out: dict[int, RigUtilisation] = {}
    for rig_id in rig_ids:
        activity = activities[rig_id]
        out[rig_id] = RigUtilisation(
            busy=bool(activity.active_run_ids),
            current_run_id=activity.active_run_ids[0] if activity.active_run_ids else None,
            active_run_ids=list(activity.active_run_ids),
            queued_runs=activity.queued_runs,
            workers_seen_recently=seen.get(rig_id, 0),
            completed_runs=activity.completed_runs,
            run_hours=activity.run_hours,
        )
    return out


def install() -> None:
    """Give rigs their utilisation source (app start)."""
    rigs.set_utilisation_source(rig_utilisations)
