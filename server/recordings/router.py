"""REST endpoints for recordings (thin: parsing of the request, then the service)."""

from __future__ import annotations

import json
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse
from pydantic import ValidationError

from server.audit import service as audit
from server.auth.deps import EngineerDep, ViewerDep
from server.body_limit import upload_endpoint
from server.config import get_settings
from server.db import SessionDep
from server.errors import BadInput
from server.ids import DbId, PageDep, Text
from server.jobs import service as jobs
from server.jobs.schemas import AsyncQuery, JobRead
from server.kit.download import download_response
from server.kit.upload import UploadForm, multipart_form_schema, read_multipart_upload
from server.kit.validation import validation_message
from server.recordings import service
from server.recordings.schemas import (
    ChannelRead,
    ChannelUpdate,
    RecordingCreate,
    RecordingList,
    RecordingRead,
    RecordingUpdate,
    ResampleRequest,
    SamplesRead,
)

router = APIRouter(prefix="/recordings", tags=["recordings"], dependencies=[ViewerDep])

_CREATE_FORM_SCHEMA = multipart_form_schema(
    "CSV/TSV, RPC III, MDF4 or .mat",
    {
        "name": {"type": "string"},
        "road_surface": {"type": "string"},
        "vehicle": {"type": "string"},
        "speed_m_s": {"type": "number"},
        "sensor_locations": {
            "type": "string",
            "description": 'JSON object, e.g. {"az_front": "front axle"}',
        },
        "notes": {"type": "string"},
        "tags": {"type": "string", "description": "comma separated, or a JSON list"},
        "sample_rate_hz": {"type": "number"},
        "time_column": {"type": "string"},
        "resample": {"type": "boolean"},
        "resample_rate_hz": {"type": "number"},
        "units": {
            "type": "string",
            "description": 'JSON object channel -> unit; "*" for every channel without one, '
            'e.g. {"AccZ": "m/s^2"}',
        },
    },
)


def _create_fields(fields: dict[str, str]) -> RecordingCreate:
    """Form strings -> RecordingCreate (tags comma separated or JSON; sensor_locations JSON)."""
    data: dict[str, Any] = {k: v for k, v in fields.items() if v.strip() != ""}
    if "tags" in data:
        raw = data["tags"].strip()
        if raw.startswith("["):
            try:
                data["tags"] = json.loads(raw)
            except (json.JSONDecodeError, RecursionError):
                raise BadInput("tags: not a JSON list") from None
        else:
            data["tags"] = raw.split(",")
    for key in ("sensor_locations", "units"):
        if key in data:
            try:
                data[key] = json.loads(data[key])
            except (json.JSONDecodeError, RecursionError):
                raise BadInput(f"{key}: not a JSON object") from None
    try:
        return RecordingCreate.model_validate(data)
    except ValidationError as exc:
        raise BadInput(validation_message(exc)) from None


def _read(rec: Any) -> RecordingRead:
    return RecordingRead.model_validate(rec, from_attributes=True)


_JOB_RESPONSE: dict[int | str, dict[str, Any]] = {
    202: {"model": JobRead, "description": "being read as a background job (or ?async=true): poll the job"}
}


def _read_by_id(session: Any, recording_id: int) -> RecordingRead:
    return _read(service.get_recording(session, recording_id))


@router.post(
    "",
    dependencies=[EngineerDep],
    status_code=201,
    response_model=RecordingRead,
    openapi_extra=_CREATE_FORM_SCHEMA,
    responses=_JOB_RESPONSE,
)
@upload_endpoint
async def create_recording(
    request: Request, session: SessionDep, async_: AsyncQuery = False
) -> RecordingRead | JSONResponse:
    """Upload a recording (multipart ``file`` + metadata fields). 409 with ``existing_id`` for a re-upload.

    A file of ROADLAB_UPLOAD_JOB_MIN_BYTES or more (or any, with ``?async=true``) is read as a
    background job (docs/jobs.md): 201 when it ends within ROADLAB_JOB_INLINE_WAIT_S, else 202 + job
    whose progress says what it reads."""
    form: UploadForm = await read_multipart_upload(request)
    try:
        meta = _create_fields(form.fields)
        assert form.file is not None
        upload = form.file
        if not (jobs.wants_async(request) or upload.size_bytes >= get_settings().upload_job_min_bytes):
            read = _read(await service.upload_recording(session, meta, upload))
            detail = {"name": read.name, "filename": upload.filename}
            await run_in_threadpool(
                audit.record_request, session, request, "recording.upload", "recording", read.id, detail
            )
            return read
        await run_in_threadpool(
            lambda: service.precheck_duplicate(upload.sha256, resample_asked=meta.resample)
        )
        params = {
            "meta": meta.model_dump(mode="json"),
            "filename": upload.filename,
            "sha256": upload.sha256,
            "size_bytes": upload.size_bytes,
        }
        return await jobs.run_as_job(  # type: ignore[no-any-return]
            request, "recording_upload", params, _read_by_id, input_file=upload.file
        )
    finally:
        form.close()


@router.post(
    "/{recording_id}/resample",
    dependencies=[EngineerDep],
    status_code=201,
    response_model=RecordingRead,
    responses=_JOB_RESPONSE,
)
async def resample_recording(
    recording_id: DbId, body: ResampleRequest, request: Request, async_: AsyncQuery = False
) -> RecordingRead | JSONResponse:
    """A uniform copy of a stored recording, stored as a new recording (the source is kept): irregular
    channels linearly interpolated at their median rate, or every channel brought to ``rate_hz``
    (polyphase). 409 with ``existing_id`` when this copy exists; 422 when there is nothing to resample.
    A background job (docs/jobs.md)."""
    params = {"recording_id": recording_id, **body.model_dump(mode="json")}
    return await jobs.run_as_job(request, "recording_resample", params, _read_by_id)  # type: ignore[no-any-return]


@router.get("", response_model=RecordingList)
def list_recordings(
    session: SessionDep,
    page: PageDep,
    surface: Annotated[
        Text | None, Query(max_length=100, description="road surface (case-insensitive)")
    ] = None,
    tag: Annotated[Text | None, Query(max_length=64)] = None,
) -> RecordingList:
    return service.list_recordings(session, offset=page.offset, limit=page.limit, surface=surface, tag=tag)


@router.get("/{recording_id}", response_model=RecordingRead)
def read_recording_endpoint(recording_id: DbId, session: SessionDep) -> RecordingRead:
    return _read(service.get_recording(session, recording_id))


@router.patch("/{recording_id}", dependencies=[EngineerDep], response_model=RecordingRead)
def update_recording(
    recording_id: DbId, changes: RecordingUpdate, request: Request, session: SessionDep
) -> RecordingRead:
    read = _read(service.update_recording(session, recording_id, changes))
    detail = changes.model_dump(mode="json", exclude_unset=True)
    audit.record_request(session, request, "recording.update", "recording", recording_id, detail)
    return read


@router.delete("/{recording_id}", dependencies=[EngineerDep], status_code=204)
def delete_recording(recording_id: DbId, request: Request, session: SessionDep) -> Response:
    name = service.get_recording(session, recording_id).name
    service.delete_recording(session, recording_id)
    audit.record_request(session, request, "recording.delete", "recording", recording_id, {"name": name})
    return Response(status_code=204)


@router.get("/{recording_id}/channels", response_model=list[ChannelRead])
def list_channels(recording_id: DbId, session: SessionDep) -> list[ChannelRead]:
    rec = service.get_recording(session, recording_id)
    return [ChannelRead.model_validate(c, from_attributes=True) for c in rec.channels]


@router.patch(
    "/{recording_id}/channels/{channel_name}", dependencies=[EngineerDep], response_model=ChannelRead
)
def update_channel(
    recording_id: DbId, channel_name: Text, changes: ChannelUpdate, session: SessionDep
) -> ChannelRead:
    """Correct the unit a channel was recorded in: the stored values are converted to SI again, the
    change is recorded in ``file_metadata.unit_changes`` and fits of the channel are flagged stale."""
    row = service.update_channel_unit(session, recording_id, channel_name, changes.unit)
    return ChannelRead.model_validate(row, from_attributes=True)


@router.get("/{recording_id}/export")
def export_recording(
    recording_id: DbId,
    session: SessionDep,
    format: Annotated[str, Query(pattern="^(csv|rpc3)$")] = "csv",
    channels: Annotated[
        Text | None, Query(description="comma-separated channel names (default: all)")
    ] = None,
    rpc3_data_type: Annotated[str, Query(pattern="^(float|int16)$")] = "float",
) -> Response:
    """The stored channels (SI units) as CSV (``t [s]`` + one column per channel) or RPC III."""
    names = [n.strip() for n in channels.split(",") if n.strip()] if channels else None
    return download_response(service.export_recording(session, recording_id, format, names, rpc3_data_type))


@router.get("/{recording_id}/channels/{channel_name}/samples", response_model=SamplesRead)
def channel_samples(
    recording_id: DbId,
    channel_name: Text,
    session: SessionDep,
    start: Annotated[
        float | None, Query(description="window start [s], same time origin as the file")
    ] = None,
    end: Annotated[float | None, Query(description="window end [s]")] = None,
    max_points: Annotated[int, Query(ge=1, le=200_000)] = 2000,
) -> SamplesRead:
    """A window of one channel, decimated to at most ``max_points`` buckets with a min/max envelope."""
    return service.channel_samples(session, recording_id, channel_name, start, end, max_points)
