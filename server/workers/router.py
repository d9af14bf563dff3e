"""HTTP routes of the worker protocol (docs/worker-protocol.md): register, claim, start, release, heartbeat, result."""

from __future__ import annotations

import json
from typing import Annotated

from fastapi import APIRouter, BackgroundTasks, File, Form, Response, UploadFile
from pydantic import ValidationError
from sqlalchemy.orm import Session

from server.audit import service as audit
from server.auth.deps import Worker, WorkerDep
from server.body_limit import upload_endpoint
from server.config import get_settings
from server.db import SessionDep, transaction
from server.errors import BadInput
from server.fatigue import service as fatigue
from server.ids import DbId
from server.jobs.child import call_in_child
from server.kit.validation import validation_message
from server.runs.schemas import RunRead
from server.workers import service
from server.workers.result_prep import digest_of, prepare_result
from server.workers.schemas import (
    ClaimResponse,
    HeartbeatBody,
    HeartbeatResponse,
    LeaseBody,
    ResultAccepted,
    ResultMeta,
    WorkerRegister,
    WorkerRegistered,
)

router = APIRouter(tags=["workers"], dependencies=[WorkerDep])  # worker tokens only, rig checked per call


@router.post("/workers/register", status_code=201, response_model=WorkerRegistered)
def register(body: WorkerRegister, worker: Worker, session: SessionDep) -> WorkerRegistered:
    """Only for the rig the worker token is bound to (403 for another)."""
    service.check_rig_name(worker, body.rig_name)
    registered = service.register(session, body)
    detail = {"worker_id": registered.worker_id, "hostname": body.hostname, "pid": body.pid}
    audit.record(session, worker, "worker.register", "rig", registered.rig_id, detail)
    return registered


@router.post(
    "/workers/{worker_id}/claim",
    response_model=ClaimResponse,
    responses={204: {"description": "nothing to run on this worker's rig"}},
)
def claim(worker_id: DbId, worker: Worker, session: SessionDep) -> ClaimResponse | Response:
    service.check_worker(session, worker, worker_id)
    claimed = service.claim(session, worker_id)
    if claimed is not None:  # an empty poll is not worth a row
        audit.record(session, worker, "worker.claim", "run", claimed.run.id, {"worker_id": worker_id})
    return Response(status_code=204) if claimed is None else claimed


@router.post("/runs/{run_id}/start", response_model=RunRead)
def start(run_id: DbId, body: LeaseBody, worker: Worker, session: SessionDep) -> RunRead:
    service.check_run(session, worker, run_id)
    run = service.start(session, run_id, body.lease_token)
    audit.record(session, worker, "run.start", "run", run_id)
    return run


@router.post("/runs/{run_id}/release", response_model=RunRead)
def release(run_id: DbId, body: LeaseBody, worker: Worker, session: SessionDep) -> RunRead:
    """A claimed run that never started goes back to the queue (no retry counted); 409 once it started
    or when the lease is lost. A run whose abort was requested ends `aborted` instead."""
    service.check_run(session, worker, run_id)
    run = service.release(session, run_id, body.lease_token)
    audit.record(session, worker, "run.release", "run", run_id, {"state": run.state})
    return run


@router.post("/runs/{run_id}/heartbeat", response_model=HeartbeatResponse)
def heartbeat(run_id: DbId, body: HeartbeatBody, worker: Worker, session: SessionDep) -> HeartbeatResponse:
    """Extends the lease; 409 when the lease is lost (the worker must fade out and not upload)."""
    service.check_run(session, worker, run_id)
    return service.heartbeat(session, run_id, body.lease_token, body.progress)


def _submit(session: Session, run_id: int, upload: service.Upload) -> ResultAccepted:
    """A small upload is parsed in the request thread (milliseconds); a large one first in a child
    process (ROADLAB_RESULT_CHILD_BYTES), the run's lease held meanwhile and no transaction open."""
    if len(upload.recording) <= get_settings().result_child_bytes:
        return service.submit_result(session, run_id, upload)
    duplicate = service.hold_lease_for_upload(run_id, upload, digest_of(upload.recording))
    if duplicate is not None:
        return duplicate
    try:
        prepared = call_in_child(
            prepare_result, upload.recording, upload.meta, what="the run result's report"
        )
    except BaseException:
        service.end_lease_hold(run_id, upload.meta.lease_token)  # refused: an ordinary lease again
        raise
    return service.submit_result(session, run_id, upload, prepared)


@router.post("/runs/{run_id}/result", response_model=ResultAccepted)
@upload_endpoint
def result(
    run_id: DbId,
    worker: Worker,
    session: SessionDep,
    meta: Annotated[str, Form(description="JSON: lease_token, status, reason, safety_events, live_metrics")],
    recording: Annotated[UploadFile, File(description="RunRecording.to_npz_bytes()")],
    background: BackgroundTasks,
) -> ResultAccepted:
    # The request's session takes SQLite's write lock at its first statement: the rig check reads
    # through its own read-only transaction, so the parse below runs before that lock is taken.
    with transaction(read_only=True) as check:
        service.check_run(check, worker, run_id)
    try:
        parsed = ResultMeta.model_validate(json.loads(meta))
    except json.JSONDecodeError as exc:
        raise BadInput(f"meta is not valid JSON: {exc}") from None
    except ValidationError as exc:
        raise BadInput(f"meta: {validation_message(exc, root='meta', max_errors=1)}") from None
    # the whole body is capped at max_upload_bytes (@upload_endpoint), so the file part is too
    data = recording.file.read()
    accepted = _submit(session, run_id, service.Upload(meta=parsed, recording=data))
    detail = {"status": parsed.status, "bytes": len(data), "duplicate": getattr(accepted, "duplicate", None)}
    audit.record(session, worker, "run.result", "run", run_id, detail)
    if not getattr(accepted, "duplicate", False):  # the damage, counted in a child once this is stored
        background.add_task(fatigue.count_run_damage, run_id)
    return accepted
