"""REST endpoints for references (thin): create from fits or an uploaded CSV, list, read, sample, delete."""

from __future__ import annotations

import json
from typing import Any, Literal

from fastapi import APIRouter, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse
from pydantic import ValidationError

from roadlab_core.loop_rate import LOOP_RATE_HZ
from roadlab_core.signal.reference import MAX_SAMPLE_RATE_HZ, MIN_SAMPLE_RATE_HZ
from roadlab_core.signal.sampled_displacement import DEFAULT_BANDWIDTH_HZ
from server.audit import service as audit
from server.auth.deps import EngineerDep, ViewerDep
from server.body_limit import upload_endpoint
from server.db import SessionDep
from server.errors import BadInput
from server.ids import MAX_DB_INT, DbId, DbIdFilter, PageDep
from server.jobs import service as jobs
from server.jobs.child import call_in_child
from server.jobs.schemas import AsyncQuery, JobRead
from server.kit.upload import multipart_form_schema, read_multipart_upload
from server.kit.validation import validation_message
from server.references import service
from server.references.schemas import (
    EnvelopeOverrides,
    ReferenceCreate,
    ReferenceList,
    ReferencePreview,
    ReferenceRead,
    ReferenceSamplesRead,
    ShapingFields,
)

router = APIRouter(prefix="/references", tags=["references"], dependencies=[ViewerDep])

_SHAPING_FIELDS = tuple(ShapingFields.model_fields)
_ENVELOPE_FIELDS = tuple(EnvelopeOverrides.model_fields)

_UPLOAD_SCHEMA = multipart_form_schema(
    "CSV with a header t, x_front, x_rear (s, m, m)",
    {
        "name": {"type": "string"},
        "rig_id": {"type": "integer"},
        "bandwidth_hz": {"type": "number", "description": f"default {DEFAULT_BANDWIDTH_HZ}"},
        **{f: {"type": "string"} for f in _SHAPING_FIELDS + _ENVELOPE_FIELDS},
    },
)


_JOB_RESPONSE: dict[int | str, dict[str, Any]] = {
    202: {"model": JobRead, "description": "still computing (or ?async=true): poll the job"}
}


@router.post(
    "", dependencies=[EngineerDep], status_code=201, response_model=ReferenceRead, responses=_JOB_RESPONSE
)
async def create_reference(
    body: ReferenceCreate, request: Request, async_: AsyncQuery = False
) -> ReferenceRead | JSONResponse:
    """Shape a reference from fits; 422 with the reason when it cannot be made rig-safe.
    A background job (docs/jobs.md): 201 when it ends within ROADLAB_JOB_INLINE_WAIT_S, else 202 + job."""
    params = {"body": body.model_dump(mode="json")}
    return await jobs.run_as_job(  # type: ignore[no-any-return]
        request,
        "reference_from_fits",
        params,
        service.read,
        precheck=lambda session: service.check_inputs(session, body),
    )


@router.post("/preview", dependencies=[EngineerDep], response_model=ReferencePreview, responses=_JOB_RESPONSE)
async def preview_reference(
    body: ReferenceCreate, request: Request, async_: AsyncQuery = False
) -> ReferencePreview | JSONResponse:
    """Build a reference from fits as POST /api/references would, but store nothing (a dry run):
    its usage against the rig's limits and x/v/a sampled for a plot; the same 422 refusals.
    A background job like creating one (docs/jobs.md); the job's result is `{"preview": ...}`."""
    params = {"body": body.model_dump(mode="json")}
    return await jobs.run_as_job(request, "reference_preview", params, service.read)  # type: ignore[no-any-return]


@router.post(
    "/upload",
    dependencies=[EngineerDep],
    status_code=201,
    response_model=ReferenceRead,
    openapi_extra=_UPLOAD_SCHEMA,
    responses=_JOB_RESPONSE,
)
@upload_endpoint
async def upload_reference(request: Request, async_: AsyncQuery = False) -> ReferenceRead | JSONResponse:
    """A displacement CSV made elsewhere (t [s], x_front [m], x_rear [m]), shaped like any other reference."""
    form = await read_multipart_upload(request)
    try:
        if form.file is None:
            raise BadInput("no 'file' part in the upload")
        fields = {k: v for k, v in form.fields.items() if v.strip() != ""}
        unknown = set(fields) - {"name", "rig_id", "bandwidth_hz", *_SHAPING_FIELDS, *_ENVELOPE_FIELDS}
        if unknown:
            raise BadInput(f"unknown form field(s): {', '.join(sorted(unknown))}")
        try:
            shaping = ShapingFields.model_validate({k: fields[k] for k in _SHAPING_FIELDS if k in fields})
            envelope = EnvelopeOverrides.model_validate(
                {k: fields[k] for k in _ENVELOPE_FIELDS if k in fields}
            )
            rig_id = int(fields["rig_id"]) if "rig_id" in fields else None
            if rig_id is not None and not 1 <= rig_id <= MAX_DB_INT:
                raise BadInput(f"rig_id must be in [1, {MAX_DB_INT}], got {rig_id}")
            bandwidth = float(fields.get("bandwidth_hz", DEFAULT_BANDWIDTH_HZ))
        except ValidationError as exc:
            raise BadInput(validation_message(exc)) from None
        except ValueError as exc:
            raise BadInput(f"rig_id / bandwidth_hz: {exc}") from None
        upload = form.file
        data = await run_in_threadpool(upload.file.read)
        params = {
            "filename": upload.filename,
            "name": fields.get("name"),
            "shaping": shaping.model_dump(mode="json"),
            "envelope": envelope.model_dump(mode="json"),
            "rig_id": rig_id,
            "bandwidth_hz": bandwidth,
        }
        # parsed, splined and shaped in the job's process (a 2000 s table no longer stops the server)
        return await jobs.run_as_job(  # type: ignore[no-any-return]
            request, "reference_upload", params, service.read, input_bytes=data
        )
    except UnicodeDecodeError:
        raise BadInput("the displacement file is not UTF-8 text (expected a CSV)") from None
    finally:
        form.close()


@router.get("", response_model=ReferenceList)
def list_references(
    session: SessionDep,
    page: PageDep,
    fit_id: DbIdFilter = None,
    kind: Literal["fits", "upload"] | None = None,
) -> ReferenceList:
    return service.list_references(session, offset=page.offset, limit=page.limit, fit_id=fit_id, kind=kind)


@router.get("/{reference_id}", response_model=ReferenceRead)
def read_reference(reference_id: DbId, session: SessionDep) -> ReferenceRead:
    return service.read(session, reference_id)


@router.get(
    "/{reference_id}/samples",
    response_model=ReferenceSamplesRead,
    responses={
        200: {"content": {"application/octet-stream": {}}, "description": "JSON, or np.savez with format=npz"}
    },
)
def reference_samples(
    reference_id: DbId,
    session: SessionDep,
    rate: float = Query(
        LOOP_RATE_HZ, ge=MIN_SAMPLE_RATE_HZ, le=MAX_SAMPLE_RATE_HZ, description="loop rate [Hz]"
    ),
    start: float | None = Query(
        None, description="first sample time [s], reference time (0 = fade-in start)"
    ),
    end: float | None = Query(None, description="last sample time [s]"),
    format: Literal["json", "npz"] = "json",
) -> Any:
    """x, v, a, jerk per actuator at t_k = k / rate. npz: arrays t_s (N,), x_m, v_m_s, a_m_s2, j_m_s3 (N, 2)."""
    limit = service.MAX_SAMPLES_NPZ if format == "npz" else service.MAX_SAMPLES_JSON
    if format == "npz":
        duration_s = service.get_reference(session, reference_id).duration_s  # 404 before any child
        if service.expected_samples(duration_s, rate, start, end) > service.CHILD_SAMPLES:
            content = call_in_child(
                service.sample_npz_in_child,
                reference_id,
                rate,
                start,
                end,
                limit,
                what="sampling the reference",
            )
        else:
            content = service.sample_reference(
                session, reference_id, rate_hz=rate, start_s=start, end_s=end, max_samples=limit
            ).to_npz_bytes()
        return Response(
            content=content,
            media_type="application/octet-stream",
            headers={"Content-Disposition": f'attachment; filename="reference-{reference_id}.npz"'},
        )
    s = service.sample_reference(
        session, reference_id, rate_hz=rate, start_s=start, end_s=end, max_samples=limit
    )
    body = {
        "reference_id": reference_id,
        "rate_hz": rate,
        "t_s": s.t_s.tolist(),
        "x_m": s.x_m.tolist(),
        "v_m_s": s.v_m_s.tolist(),
        "a_m_s2": s.a_m_s2.tolist(),
        "j_m_s3": s.j_m_s3.tolist(),
    }
    return Response(content=json.dumps(body), media_type="application/json")


@router.delete("/{reference_id}", dependencies=[EngineerDep], status_code=204)
def delete_reference(reference_id: DbId, request: Request, session: SessionDep) -> Response:
    """409 while runs or campaign blocks use the reference."""
    service.delete_reference(session, reference_id)
    audit.record_request(session, request, "reference.delete", "reference", reference_id)
    return Response(status_code=204)
