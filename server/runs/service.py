"""Run logic: create (with the envelope pre-check), read, abort, and what follows a terminal state.

Domains that build on runs (campaigns) hear of a run reaching a terminal state through
`on_terminal`, a hook they register at app start: runs never import them.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import TYPE_CHECKING, Any

from sqlalchemy.orm import Session

from roadlab_core import __version__
from server.auth.principal import Principal
from server.config import get_settings
from server.db import utcnow
from server.errors import BadInput, Forbidden, NotFound
from server.rigs import service as rigs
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

if TYPE_CHECKING:
    from server.rigs.models import Rig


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
    created_by: str | None = None,
) -> Run:
    """Validate and add a queued run (flushed, so it has an id). It records the rig's limits version
    and who set it, and who queued it (whose per-run overrides tightened them)."""
    limits = checked_limits(rig, reference, overrides)
    version = rigs.limit_version_of(session, rig)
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
        limits_version=rig.limits_version,
        limits_set_by=version.set_by if version else None,
        created_by=created_by,
    )
    session.add(run)
    session.flush()
    return run


def may_start_runs_on(actor: Principal, rig: Rig) -> None:
    """Only operators start runs on a physical rig (engineers: simulated rigs); 403 otherwise."""
    if rig.kind != "sim" and not actor.at_least("operator"):
        raise Forbidden(
            f"rig {rig.name!r} is a physical ({rig.kind}) rig: only an operator may start runs on it"
            f" ({actor.user_name} is {actor.role})"
        )


def create_run(session: Session, body: RunCreate, actor: Principal) -> Run:
    rig = get_rig(session, body.rig_id)
    may_start_runs_on(actor, rig)
    reference = load_reference(session, body.reference_id)
    return new_run(
        session,
        rig=rig,
        reference=reference,
        controller=body.controller,
        overrides=body.limits,
        priority=body.priority,
        not_before=body.not_before,
        created_by=actor.label,
    )


def queue_run(
    session: Session, *, rig_id: int, reference_id: int, controller: ControllerSpec, created_by: str | None
) -> Run:
    """A queued run of a stored reference on a rig with the rig's limits (for domains that queue runs
    themselves, e.g. drive iterations); the same checks and traceability as `create_run`."""
    return new_run(
        session,
        rig=get_rig(session, rig_id),
        reference=load_reference(session, reference_id),
        controller=controller,
        overrides=RigLimitOverrides(),
        priority=0,
        created_by=created_by,
    )


def get_run(session: Session, run_id: int, *, for_update: bool = False) -> Run:
    run = repository.get_run(session, run_id, for_update=for_update)
    if run is None:
        raise NotFound(f"run {run_id} not found")
    return run


def states_of(session: Session, run_ids: Sequence[int]) -> dict[int, str]:
    """{run id: state} of the runs that exist among `run_ids` (one query)."""
    return repository.states_of(session, run_ids)


def has_result(session: Session, run_id: int) -> bool:
    return repository.result_of(session, run_id) is not None


def result_of(session: Session, run_id: int) -> RunResult | None:
    """The run's accepted result, or None."""
    return repository.result_of(session, run_id)


def results_of(session: Session, run_ids: Sequence[int]) -> dict[int, RunResult]:
    return repository.results_of(session, run_ids)


def add_result(session: Session, **fields: Any) -> RunResult:
    """Store a run's accepted result (the `RunResult` columns as keywords)."""
    result = RunResult(**fields)
    repository.add(session, result)
    return result


def claim_next_run(
    session: Session, rig: Rig, *, worker_id: int, lease_token: str, now: datetime, lease_expires_at: datetime
) -> int | None:
    """Atomically lease the rig's best claimable queued run to `worker_id`; its id, or None."""
    if rig.kind == "udp":  # one run at a time: concurrent claimers queue on the rig's row
        rigs.lock_rig(session, rig.id)
    return repository.claim_next_run(
        session, rig, worker_id=worker_id, lease_token=lease_token, now=now, lease_expires_at=lease_expires_at
    )


@dataclass(frozen=True)
class RigActivity:
    """What the runs of one rig amount to, for its utilisation."""

    active_run_ids: tuple[int, ...]  # claimed or running, oldest first
    queued_runs: int
    completed_runs: int
    run_hours: float  # sum of started -> finished over finished runs [h]


def rig_activities(session: Session, rig_ids: Sequence[int]) -> dict[int, RigActivity]:
    """The activity of each rig in `rig_ids`, in a fixed number of queries (not a few per rig)."""
    active = repository.active_run_ids_of_rigs(session, rig_ids)
    counts = repository.count_runs_of_rigs(session, rig_ids, ("queued", "completed"))
    seconds = repository.run_seconds_of_rigs(session, rig_ids)
    return {
        rig_id: RigActivity(
            active_run_ids=tuple(active.get(rig_id, ())),
            queued_runs=counts[(rig_id, "queued")],
            completed_runs=counts[(rig_id, "completed")],
            run_hours=seconds.get(rig_id, 0.0) / 3600.0,
        )
        for rig_id in rig_ids
    }


def runs_of_campaign(session: Session, campaign_id: int) -> Sequence[Run]:
    return repository.runs_of_campaign(session, campaign_id)


def completed_per_block(session: Session, campaign_id: int) -> Counter[int]:
    return repository.completed_per_block(session, campaign_id)


def pending_run_of_campaign(session: Session, campaign_id: int) -> Run | None:
    return repository.pending_run_of_campaign(session, campaign_id)


def abort_queued(run: Run, now: datetime, reason: str) -> None:
    """End a queued run `aborted` (no retry, no listeners: the caller decides what follows)."""
    transition(run, "aborted", now, reason)


def request_abort(run: Run, now: datetime) -> None:
    """Flag a claimed/running run: its worker fades out and uploads `aborted`."""
    if not run.abort_requested:
        run.abort_requested = True
        run.abort_requested_at = now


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
            limits_version=run.limits_version,
            limits_set_by=run.limits_set_by,
            created_by=run.created_by,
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
    with_result = repository.with_result(session, [run.id for run in rows])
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
            request_abort(run, now)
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
    "limits_version",
    "limits_set_by",
    "created_by",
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


TerminalListener = Callable[[Session, Run, Run | None, datetime], None]
"""Called as listener(session, run, retry or None, now) once per run reaching a terminal state."""

_terminal_listeners: dict[str, TerminalListener] = {}


def on_terminal(name: str, listener: TerminalListener) -> None:
    """Register (or replace) the listener called `name`; campaigns register theirs at app start."""
    _terminal_listeners[name] = listener


def after_terminal(session: Session, run: Run, now: datetime) -> Run | None:
    """Retry policy, then the registered listeners, after `run` reached a terminal state; the retry, if any."""
    retry = retry_of(session, run, now) if run.state == "interrupted" else None
    for listener in _terminal_listeners.values():
        listener(session, run, retry, now)
    session.flush()
    return retry


def reap_expired_leases(session: Session, now: datetime | None = None) -> list[int]:
    """Interrupt every run past its lease, then apply the retry policy and campaign rules."""
    now = now or utcnow()
    ids = repository.interrupt_expired_leases(session, now)
    for run_id in ids:
        after_terminal(session, get_run(session, run_id), now)
    return ids


# ---- the routes' use cases (each returns what the route answers) ------------------------------------


def create(session: Session, body: RunCreate, actor: Principal) -> RunRead:
    return to_read(create_run(session, body, actor), result=False)


def abort(session: Session, run_id: int) -> RunRead:
    run = abort_run(session, run_id)
    return to_read(run, result=has_result(session, run.id))
