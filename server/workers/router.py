"""HTTP routes of the worker protocol (docs/worker-protocol.md): register, claim, start, release, heartbeat, result."""

from __future__ import annotations

import json
from typing import Annotated

from fastapi import APIRouter, File, Form, Response, UploadFile
from pydantic import ValidationError

from server.body_limit import upload_endpoint
from server.db import SessionDep
from server.errors import BadInput
from server.ids import DbId
from server.runs.schemas import RunRead
from server.runs.service import to_read as run_read
from server.workers import service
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

router = APIRouter(tags=["workers"])


@router.post("/workers/register", status_code=201, response_model=WorkerRegistered)
def register(body: WorkerRegister, session: SessionDep) -> WorkerRegistered:
    return service.register(session, body)


@router.post(
    "/workers/{worker_id}/claim",
    response_model=ClaimResponse,
    responses={204: {"description": "nothing to run on this worker's rig"}},
)
def claim(worker_id: DbId, session: SessionDep) -> ClaimResponse | Response:
    claimed = service.claim(session, worker_id)
    return Response(status_code=204) if claimed is None else claimed


@router.post("/runs/{run_id}/start", response_model=RunRead)
def start(run_id: DbId, body: LeaseBody, session: SessionDep) -> RunRead:
    return run_read(service.start(session, run_id, body.lease_token), result=False)


@router.post("/runs/{run_id}/release", response_model=RunRead)
def release(run_id: DbId, body: LeaseBody, session: SessionDep) -> RunRead:
    """A claimed run that never started goes back to the queue (no retry counted); 409 once it started
    or when the lease is lost. A run whose abort was requested ends `aborted` instead."""
    return run_read(service.release(session, run_id, body.lease_token), result=False)


@router.post("/runs/{run_id}/heartbeat", response_model=HeartbeatResponse)
def heartbeat(run_id: DbId, body: HeartbeatBody, session: SessionDep) -> HeartbeatResponse:
    """Extends the lease; 409 when the lease is lost (the worker must fade out and not upload)."""
    return service.heartbeat(session, run_id, body.lease_token, body.progress)


@router.post("/runs/{run_id}/result", response_model=ResultAccepted)
@upload_endpoint
def result(
    run_id: DbId,
    session: SessionDep,
    meta: Annotated[str, Form(description="JSON: lease_token, status, reason, safety_events, live_metrics")],
    recording: Annotated[UploadFile, File(description="RunRecording.to_npz_bytes()")],
) -> ResultAccepted:
    try:
        parsed = ResultMeta.model_validate(json.loads(meta))
    except json.JSONDecodeError as exc:
        raise BadInput(f"meta is not valid JSON: {exc}") from None
    except ValidationError as exc:
        raise BadInput(f"meta: {_first_error(exc)}") from None
    # the whole body is capped at max_upload_bytes (@upload_endpoint), so the file part is too
    data = recording.file.read()
    return service.submit_result(session, run_id, service.Upload(meta=parsed, recording=data))


def _first_error(exc: ValidationError) -> str:
    err = exc.errors()[0]
    where = ".".join(str(p) for p in err.get("loc", ())) or "meta"
    return f"{where}: {err.get('msg', 'invalid')}"
