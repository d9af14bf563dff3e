"""Run logic: create (with the envelope pre-check), read, abort, and what follows a terminal state."""

from __future__ import annotations

from datetime import datetime, timedelta

from sqlalchemy import select
from sqlalchemy.orm import Session

from server import __version__
from server.config import get_settings
from server.db import utcnow
from server.errors import BadInput, NotFound
from server.rigs.models import Rig
from server.rigs.schemas import RigGeometry, RigLimitOverrides, RigLimits
from server.rigs.service import get_rig
from server.runs import repository
from server.runs.lifecycle import transition
from server.runs.limits import effective_limits, envelope_violations
from server.runs.models import ACTIVE_STATES, Run, RunResult
from server.runs.reference_source import ReferenceInfo, load_reference
from server.runs.schemas import (
    ControllerSpec,
    RunCreate,
    RunList,
    RunProgress,
    RunRead,
    RunTimestamps,
    RunTraceability,
)


def checked_limits(rig: Rig, reference: ReferenceInfo, overrides: RigLimitOverrides) -> RigLimits:
    """Effective limits of a run of `reference` on `rig`; BadInput (422) naming every violation."""
    limits = effective_limits(RigLimits(**rig.limits), overrides)
    reasons = envelope_violations(reference.peaks, RigGeometry(**rig.geometry), limits)
    if reasons:
        raise BadInput(
            f"reference {reference.reference_id} does not fit rig {rig.name!r}: " + "; ".join(reasons)
        )
    return limits


def new_run(
    session: Session,
    *,
    rig: Rig,
    reference: ReferenceInfo,
    controller: ControllerSpec,
    overrides: RigLimitOverrides,
    priority: int,
    not_before: datetime | None = None,
    campaign_id: int | None = None,
    block_id: int | None = None,
    repetition: int | None = None,
) -> Run:
    """Validate and add a queued run (flushed, so it has an id)."""
    limits = checked_limits(rig, reference, overrides)
    run = Run(
        rig_id=rig.id,
        reference_id=reference.reference_id,
        campaign_id=campaign_id,
        block_id=block_id,
        repetition=repetition,
        controller_kind=controller.kind,
        gains=dict(controller.gains),
        limit_overrides=overrides.model_dump(exclude_none=True),
        limits=limits.model_dump(exclude_none=True),
        priority=priority,
        state="queued",
        attempt=1,
        not_before=not_before,
        created_at=utcnow(),
        abort_requested=False,
        reference_duration_s=reference.duration_s,
        fit_id=reference.fit_id,
        rear_fit_id=reference.rear_fit_id,
        recording_id=reference.recording_id,
        server_version=__version__,
    )
    session.add(run)
    session.flush()
    return run


def create_run(session: Session, body: RunCreate) -> Run:
    rig = get_rig(session, body.rig_id)
    reference = load_reference(session, body.reference_id)
    return new_run(
        session,
        rig=rig,
        reference=reference,
        controller=body.controller,
        overrides=body.limits,
        priority=body.priority,
        not_before=body.not_before,
    )


def get_run(session: Session, run_id: int, *, for_update: bool = False) -> Run:
    run = repository.get_run(session, run_id, for_update=for_update)
    if run is None:
        raise NotFound(f"run {run_id} not found")
    return run


def has_result(session: Session, run_id: int) -> bool:
    return session.execute(select(RunResult.run_id).where(RunResult.run_id == run_id)).first() is not None


def to_read(run: Run, *, result: bool) -> RunRead:
    controller = ControllerSpec(kind=run.controller_kind, gains=run.gains)  # type: ignore[arg-type]
    limits = RigLimits(**run.limits)
    return RunRead(
        id=run.id,
        state=run.state,  # type: ignore[arg-type]
        terminal_reason=run.terminal_reason,
        rig_id=run.rig_id,
        reference_id=run.reference_id,
        campaign_id=run.campaign_id,
        block_id=run.block_id,
        repetition=run.repetition,
        controller=controller,
        limits=limits,
        limit_overrides=run.limit_overrides,
        priority=run.priority,
        attempt=run.attempt,
        retry_of_id=run.retry_of_id,
        retried_by_id=run.retried_by_id,
        abort_requested=run.abort_requested,
        reference_duration_s=run.reference_duration_s,
        timestamps=RunTimestamps(
            created_at=run.created_at,
            claimed_at=run.claimed_at,
            started_at=run.started_at,
            finished_at=run.finished_at,
            heartbeat_at=run.heartbeat_at,
            abort_requested_at=run.abort_requested_at,
            not_before=run.not_before,
        ),
        progress=RunProgress(**run.progress) if run.progress else None,
        lease_expires_at=run.lease_expires_at,
        traceability=RunTraceability(
            reference_id=run.reference_id,
            fit_id=run.fit_id,
            rear_fit_id=run.rear_fit_id,
            recording_id=run.recording_id,
            controller_kind=controller.kind,
            gains=controller.gains,
            limits=limits,
            server_version=run.server_version,
            worker_software_version=run.worker_software_version,
            worker_id=run.worker_id,
        ),
        has_result=result,
    )


def read_run(session: Session, run_id: int) -> RunRead:
    run = get_run(session, run_id)
    return to_read(run, result=has_result(session, run.id))


def list_runs(
    session: Session,
    *,
    state: str | None,
    rig_id: int | None,
    campaign_id: int | None,
    offset: int,
    limit: int,
) -> RunList:
    rows, total = repository.list_runs(
        session, state=state, rig_id=rig_id, campaign_id=campaign_id, offset=offset, limit=limit
    )
    with_result = {
        r
        for (r,) in session.execute(
            select(RunResult.run_id).where(RunResult.run_id.in_([run.id for run in rows]))
        ).all()
    }
    items = [to_read(run, result=run.id in with_result) for run in rows]
    return RunList(items=items, total=total, offset=offset, limit=limit)


def abort_run(session: Session, run_id: int, reason: str = "aborted by operator") -> Run:
    """Queued: aborted at once. Claimed/running: flag it; the worker fades out and uploads `aborted`."""
    run = get_run(session, run_id, for_update=True)
    now = utcnow()
    if run.state == "queued":
        transition(run, "aborted", now, reason)
        session.flush()
        after_terminal(session, run, now)
    elif run.state in ACTIVE_STATES:
        if not run.abort_requested:
            run.abort_requested = True
            run.abort_requested_at = now
            session.flush()
    else:
        transition(run, "aborted", now, reason)  # raises the 409 naming the terminal state
    return run


# What a retry takes over unchanged from the attempt it repeats (JSON columns are copied apart).
_RUN_SPEC_COLUMNS = (
    "rig_id",
    "reference_id",
    "campaign_id",
    "block_id",
    "repetition",
    "controller_kind",
    "priority",
    "reference_duration_s",
    "fit_id",
    "rear_fit_id",
    "recording_id",
)


def retry_of(session: Session, run: Run, now: datetime) -> Run | None:
    """A new queued attempt of an interrupted sim-rig run, or None when the policy forbids one.

    Physical (udp) rigs are never retried: the vehicle was already shaken. Sim runs get at most
    `run_max_retries` further attempts, attempt k+1 claimable `retry_backoff_s * 2**(k-1)` later.
    """
    settings = get_settings()
    rig = get_rig(session, run.rig_id)
    if rig.kind != "sim" or run.state != "interrupted" or run.attempt > settings.run_max_retries:
        return None
    if run.abort_requested:  # the operator wanted it stopped; a lost worker does not undo that
        return None
    if run.retried_by_id is not None:
        return None
    spec = {column: getattr(run, column) for column in _RUN_SPEC_COLUMNS}
    retry = Run(
        **spec,
        gains=dict(run.gains),
        limit_overrides=dict(run.limit_overrides),
        limits=dict(run.limits),
        state="queued",
        attempt=run.attempt + 1,
        retry_of_id=run.id,
        not_before=now + timedelta(seconds=settings.retry_backoff_s * 2 ** (run.attempt - 1)),
        created_at=now,
        abort_requested=False,
        server_version=__version__,
    )
    session.add(retry)
    session.flush()
    run.retried_by_id = retry.id
    return retry


def after_terminal(session: Session, run: Run, now: datetime) -> Run | None:
    """Retry policy and campaign scheduling after `run` reached a terminal state; the retry, if any."""
    from server.campaigns.scheduler import on_run_terminal  # campaigns build on runs

    retry = retry_of(session, run, now) if run.state == "interrupted" else None
    if run.campaign_id is not None:
        on_run_terminal(session, run, retry, now)
    session.flush()
    return retry


def reap_expired_leases(session: Session, now: datetime | None = None) -> list[int]:
    """Interrupt every run past its lease, then apply the retry policy and campaign rules."""
    now = now or utcnow()
    ids = repository.interrupt_expired_leases(session, now)
    for run_id in ids:
        after_terminal(session, get_run(session, run_id), now)
    return ids
