"""Drive-iteration logic: create (cheap refusals first), read with steps and convergence, FRF, abort,
and what follows each of its runs (the runs domain's terminal hook queues the next step's job)."""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from datetime import datetime
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from roadlab_core.errors import InvalidInput
from roadlab_core.iteration.plan import frf_dict, frf_from_npz
from roadlab_core.rig_description import PLANT_PARAMETERS
from server.auth.principal import Principal
from server.db import utcnow
from server.errors import BadInput, Conflict, NotFound
from server.iterations import repository, steps
from server.iterations.models import ACTIVE_STATES, DriveIteration, DriveIterationStep
from server.iterations.schemas import (
    Convergence,
    FrfRead,
    IterationCreate,
    IterationList,
    IterationRead,
    IterationSettingsIn,
    StepRead,
)
from server.jobs import service as jobs
from server.recordings import service as recordings
from server.rigs import service as rigs
from server.runs import service as runs
from server.runs.models import ACTIVE_STATES as RUN_ACTIVE_STATES
from server.runs.models import Run

RESPONSE_UNIT = "m/s^2"


def _check(session: Session, body: IterationCreate, actor: Principal) -> None:
    """The refusals answered at once (404 unknown recording, channel or rig; 403; 422 with the reason)."""
    rig = rigs.get_rig(session, body.rig_id)
    runs.may_start_runs_on(actor, rig)
    if rig.kind != "sim":
        raise BadInput(
            f"rig {rig.name!r} is a physical ({rig.kind}) rig: drive iteration plays simulated rigs only so far "
            "(their response channels come from the plant; docs/drive-iteration.md)"
        )
    if not (rig.plant or {}).get("with_bike", PLANT_PARAMETERS["with_bike"].default):
        raise BadInput(
            f"rig {rig.name!r} has with_bike=false: it records no axle accelerations to iterate on"
        )
    rec = recordings.get_recording(session, body.recording_id)
    units = {c.name: c.unit for c in rec.channels}
    for response, channel in body.channels.items():
        if channel not in units:
            raise NotFound(f"recording {rec.id} has no channel {channel!r}")
        if units[channel] != RESPONSE_UNIT:
            raise BadInput(
                f"recording channel {channel!r} is in {units[channel]!r}; {response} is an acceleration: "
                f"map a channel in {RESPONSE_UNIT} (or g, converted at upload)"
            )
    if body.start_s is not None and body.end_s is not None and body.end_s <= body.start_s:
        raise BadInput(f"end_s ({body.end_s} s) must be after start_s ({body.start_s} s)")


def create(session: Session, body: IterationCreate, actor: Principal) -> IterationRead:
    """Store the iteration and queue its first step (the target read, the probe run queued)."""
    _check(session, body, actor)
    row = DriveIteration(
        name=(body.name or f"{', '.join(body.channels.values())} of recording {body.recording_id}")[:200],
        rig_id=body.rig_id,
        recording_id=body.recording_id,
        channel_map=dict(body.channels),
        start_s=body.start_s,
        end_s=body.end_s,
        controller_kind=body.controller.kind,
        gains=dict(body.controller.gains),
        settings=body.settings.model_dump(),
        state="queued",
        message="queued: reading the target",
        converged=False,
        created_by=actor.label,
        created_at=utcnow(),
    )
    try:
        steps.core_settings(row)  # the numerics' own checks (bands against the noise band, ...)
    except InvalidInput as exc:
        raise BadInput(exc.detail) from None
    repository.add(session, row)
    row.job_id = jobs.queue_in(session, steps.TASK_KIND, {"iteration_id": row.id}, created_by=actor.label).id
    return to_read(session, row)


def get_iteration(session: Session, iteration_id: int, *, for_update: bool = False) -> DriveIteration:
    row = repository.get(session, iteration_id, for_update=for_update)
    if row is None:
        raise NotFound(f"drive iteration {iteration_id} not found")
    return row


def _progress(
    row: DriveIteration, step_rows: Sequence[DriveIterationStep], run_states: dict[int, str]
) -> float:
    if row.state not in ACTIVE_STATES:
        return 1.0
    done = sum(1 for st in step_rows if st.run_id is not None and run_states.get(st.run_id) == "completed")
    return min(done / steps.planned_runs(row), 0.99)


def _step_read(st: DriveIterationStep, run_states: dict[int, str]) -> StepRead:
    return StepRead(
        kind=st.kind,  # type: ignore[arg-type]
        index=st.drive_index,
        run_id=st.run_id,
        run_state=run_states.get(st.run_id) if st.run_id is not None else None,
        reference_id=st.reference_id,
        gain=st.gain,
        limited_by=st.limited_by,
        noise_rms_m=st.noise_rms_m,
        worst_rms_error=st.worst_rms_error,
        scores=st.scores,
    )


def _convergence(row: DriveIteration, step_rows: Sequence[DriveIterationStep]) -> Convergence:
    scored = [st for st in step_rows if st.kind == "drive" and st.scores is not None]
    return Convergence(
        index=[int(st.drive_index or 0) for st in scored],
        worst_rms_error=[float(st.worst_rms_error or 0.0) for st in scored],
        rms_error={
            name: [float(next(c["rms_error"] for c in st.scores or [] if c["name"] == name)) for st in scored]
            for name in row.channel_map
        },
    )


def _job_failure(session: Session, row: DriveIteration) -> str | None:
    """Why the pending step's job ended without storing its step (a bug or a limit), or None."""
    if row.job_id is None or row.state not in ACTIVE_STATES:
        return None
    try:
        job = jobs.get_job(session, row.job_id)
    except NotFound:
        return None
    if job.state not in ("failed", "cancelled"):
        return None
    detail = (job.error or {}).get("detail", job.message)
    return f"the step's job {job.id} {job.state}: {detail}"


def to_read(session: Session, row: DriveIteration, *, with_steps: bool = True) -> IterationRead:
    step_rows = repository.steps_of(session, row.id)
    run_states = runs.states_of(session, [st.run_id for st in step_rows if st.run_id is not None])
    failure = _job_failure(session, row)
    return IterationRead(
        id=row.id,
        name=row.name,
        state="failed" if failure else row.state,  # type: ignore[arg-type]
        message=failure or row.message,
        progress=_progress(row, step_rows, run_states),
        rig_id=row.rig_id,
        recording_id=row.recording_id,
        channels=row.channel_map,
        start_s=row.start_s,
        end_s=row.end_s,
        controller={"kind": row.controller_kind, "gains": row.gains},  # type: ignore[arg-type]
        settings=IterationSettingsIn(**row.settings),
        stop_reason=failure or row.stop_reason,
        converged=row.converged,
        unmet=row.unmet,
        best_index=row.best_index,
        final_reference_id=row.final_reference_id,
        identification=row.identification,
        job_id=row.job_id,
        created_by=row.created_by,
        created_at=row.created_at,
        finished_at=row.finished_at,
        steps=[_step_read(st, run_states) for st in step_rows] if with_steps else [],
        convergence=_convergence(row, step_rows),
    )


def read(session: Session, iteration_id: int) -> IterationRead:
    return to_read(session, get_iteration(session, iteration_id))


def list_iterations(
    session: Session, *, offset: int, limit: int, rig_id: int | None = None, state: str | None = None
) -> IterationList:
    rows, total = repository.page(session, offset=offset, limit=limit, rig_id=rig_id, state=state)
    items = [to_read(session, r, with_steps=False) for r in rows]
    return IterationList(items=items, total=total, offset=offset, limit=limit)


def frf(session: Session, iteration_id: int) -> FrfRead:
    """The current FRF for plots; 409 before the identification run has been analysed."""
    row = get_iteration(session, iteration_id)
    full = repository.get(session, iteration_id, with_arrays=True)
    assert full is not None
    if full.frf_npz is None:
        raise Conflict(f"drive iteration {iteration_id} has no FRF yet (state {row.state}: {row.message})")
    estimate = frf_from_npz(full.frf_npz)
    band = (float(row.settings["band_low_hz"]), float(row.settings["band_high_hz"]))
    data: dict[str, Any] = frf_dict(estimate, band)
    for key in ("magnitude", "phase_deg", "coherence"):  # JSON has no NaN: a line without drive power is 0
        data[key] = np.nan_to_num(np.asarray(data[key], dtype=float)).tolist()
    return FrfRead(
        frequency_hz=data["frequency_hz"],
        magnitude=data["magnitude"],
        phase_deg=data["phase_deg"],
        coherence=data["coherence"],
        responses=list(row.channel_map),
        drives=data["drives"],
        units={"magnitude": "(m/s^2)/m", "phase_deg": "deg", "coherence": "1", "frequency_hz": "Hz"},
        band_hz=list(band),
        n_averages=estimate.n_averages,
    )


def abort(session: Session, iteration_id: int, actor: Principal) -> IterationRead:
    """Stop an active iteration: its queued or playing run is aborted, its pending step's job cancelled. 409 if it ended."""
    row = get_iteration(session, iteration_id, for_update=True)
    if row.state not in ACTIVE_STATES:
        raise Conflict(f"drive iteration {iteration_id} already {row.state}")
    now = utcnow()
    row.state, row.finished_at = "aborted", now
    row.stop_reason = row.message = f"aborted by {actor.user_name}"
    job_id, row.job_id = row.job_id, None
    session.flush()
    if job_id is not None:
        with contextlib.suppress(
            Conflict, NotFound
        ):  # it ended meanwhile: its write sees the iteration aborted
            jobs.cancel(session, job_id)
    for st in repository.steps_of(session, row.id):
        if st.run_id is not None and runs.get_run(session, st.run_id).state in ("queued", *RUN_ACTIVE_STATES):
            runs.abort_run(session, st.run_id, f"drive iteration {row.id} aborted")
    return to_read(session, row)


# ---- what follows a run ---------------------------------------------------------------------------


def on_run_terminal(session: Session, run: Run, retry: Run | None, now: datetime) -> None:
    """A run of an iteration ended: completed -> queue the next step; retried -> follow the retry;
    failed, aborted or interrupted -> the iteration stops with that reason."""
    step = repository.step_of_run(session, run.id)
    if step is None:
        return
    row = repository.get(session, step.iteration_id, for_update=True)
    if row is None or row.state not in ACTIVE_STATES:
        return
    label = step.kind if step.drive_index is None else f"drive {step.drive_index}"
    if retry is not None:
        step.run_id = retry.id
        row.message = f"{label}: run {run.id} was interrupted; retried as run {retry.id}"
    elif run.state == "completed":
        job = jobs.queue_in(session, steps.TASK_KIND, {"iteration_id": row.id, "run_id": run.id})
        row.job_id = job.id
        row.message = f"{label}: run {run.id} completed; computing the next step"
    else:
        reason = f"the {label} run {run.id} ended {run.state}: {run.terminal_reason or 'no reason recorded'}"
        row.state = "aborted" if run.state == "aborted" else "failed"
        row.stop_reason, row.message, row.finished_at = reason, reason[:500], now
    session.flush()


def install() -> None:
    """Register with the runs domain (main.install_domain_hooks): it never imports iterations."""
    runs.on_terminal("iterations", on_run_terminal)
