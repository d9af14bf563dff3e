"""REST endpoints for recordings (thin: parsing of the request, then the service)."""

from __future__ import annotations

import json
from pathlib import PurePath
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, StreamingResponse
from pydantic import ValidationError
from starlette.background import BackgroundTask

from server.body_limit import upload_endpoint
from server.db import SessionDep, new_session
from server.errors import BadInput
from server.ids import DbId, PageDep, Text
from server.recordings import export, repository, service
from server.recordings.decimate import min_max_envelope
from server.recordings.readers import read_recording
from server.recordings.resample import make_uniform
from server.recordings.schemas import (
    ChannelRead,
    RecordingCreate,
    RecordingList,
    RecordingRead,
    RecordingSummary,
    RecordingUpdate,
    SamplesRead,
)
from server.recordings.upload import UploadForm, read_multipart_upload

router = APIRouter(prefix="/recordings", tags=["recordings"])

_CREATE_FORM_SCHEMA: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file"],
                    "properties": {
                        "file": {
                            "type": "string",
                            "format": "binary",
                            "description": "CSV/TSV, RPC III, MDF4 or .mat",
                        },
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
                    },
                }
            }
        },
    }
}


def _validation_detail(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "body"
        parts.append(f"{loc}: {err['msg']}")
    return "; ".join(parts)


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
    if "sensor_locations" in data:
        try:
            data["sensor_locations"] = json.loads(data["sensor_locations"])
        except (json.JSONDecodeError, RecursionError):
            raise BadInput("sensor_locations: not a JSON object") from None
    try:
        return RecordingCreate.model_validate(data)
    except ValidationError as exc:
        raise BadInput(_validation_detail(exc)) from None


def _precheck_duplicate(sha256: str) -> None:
    with new_session() as session:
        service.check_not_duplicate(session, sha256)


def _read(rec: Any) -> RecordingRead:
    return RecordingRead.model_validate(rec, from_attributes=True)


@router.post("", status_code=201, response_model=RecordingRead, openapi_extra=_CREATE_FORM_SCHEMA)
@upload_endpoint
async def create_recording(request: Request, session: SessionDep) -> RecordingRead:
    """Upload a recording (multipart ``file`` + metadata fields). 409 with ``existing_id`` for a re-upload."""
    form: UploadForm = await read_multipart_upload(request)
    try:
        meta = _create_fields(form.fields)
        assert form.file is not None
        upload = form.file
        # Early 409 in a short session of its own: the request's session must not open its
        # transaction (on SQLite: take the write lock) before the slow parsing is done.
        await run_in_threadpool(_precheck_duplicate, upload.sha256)

        def parse() -> Any:
            parsed = read_recording(
                upload.file, upload.filename, sample_rate_hz=meta.sample_rate_hz, time_column=meta.time_column
            )
            if meta.resample or meta.resample_rate_hz:
                parsed = make_uniform(parsed, meta.resample_rate_hz)
            return parsed, service.encode_recording(parsed)

        parsed, encoded = await run_in_threadpool(parse)
        if meta.name is None:
            meta = meta.model_copy(update={"name": PurePath(upload.filename).stem[:200] or upload.filename})

        def store() -> RecordingRead:
            rec = service.create_recording(
                session,
                parsed,
                meta,
                original_filename=upload.filename,
                sha256=upload.sha256,
                size_bytes=upload.size_bytes,
                encoded=encoded,
            )
            return _read(rec)

        return await run_in_threadpool(store)
    finally:
        form.close()


@router.get("", response_model=RecordingList)
def list_recordings(
    session: SessionDep,
    page: PageDep,
    surface: Annotated[
        Text | None, Query(max_length=100, description="road surface (case-insensitive)")
    ] = None,
    tag: Annotated[Text | None, Query(max_length=64)] = None,
) -> RecordingList:
    rows, total = repository.page(session, limit=page.limit, offset=page.offset, surface=surface, tag=tag)
    return RecordingList(
        items=[RecordingSummary.model_validate(r, from_attributes=True) for r in rows],
        total=total,
        limit=page.limit,
        offset=page.offset,
    )


@router.get("/{recording_id}", response_model=RecordingRead)
def read_recording_endpoint(recording_id: DbId, session: SessionDep) -> RecordingRead:
    return _read(service.get_recording(session, recording_id))


@router.patch("/{recording_id}", response_model=RecordingRead)
def update_recording(recording_id: DbId, changes: RecordingUpdate, session: SessionDep) -> RecordingRead:
    return _read(service.update_recording(session, recording_id, changes))


@router.delete("/{recording_id}", status_code=204)
def delete_recording(recording_id: DbId, session: SessionDep) -> Response:
    service.delete_recording(session, recording_id)
    return Response(status_code=204)


@router.get("/{recording_id}/channels", response_model=list[ChannelRead])
def list_channels(recording_id: DbId, session: SessionDep) -> list[ChannelRead]:
    rec = service.get_recording(session, recording_id)
    return [ChannelRead.model_validate(c, from_attributes=True) for c in rec.channels]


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
    rec = service.get_recording(session, recording_id)
    names = [n.strip() for n in channels.split(",") if n.strip()] if channels else None
    chans = service.load_recording_channels(session, recording_id, names)
    stem = PurePath(rec.original_filename).stem or f"recording-{recording_id}"
    safe_stem = "".join(c if c.isalnum() or c in "-_." else "_" for c in stem)[:100]
    if format == "csv":
        export.common_time_base(chans)  # refuse before the response starts
        return StreamingResponse(
            export.csv_chunks(chans),
            media_type="text/csv",
            headers={"Content-Disposition": f'attachment; filename="{safe_stem}.csv"'},
        )
    path = export.write_rpc3(chans, data_type=rpc3_data_type)
    return FileResponse(
        path,
        media_type="application/octet-stream",
        filename=f"{safe_stem}.rsp",
        background=BackgroundTask(path.unlink, missing_ok=True),
    )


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
    win = service.load_window(session, recording_id, channel_name, start, end)
    env = min_max_envelope(win.t, win.samples, max_points)
    ch = win.channel
    return SamplesRead(
        name=ch.name,
        unit=ch.unit,
        sample_rate_hz=ch.sample_rate_hz,
        start_s=float(win.t[0]) if win.t.size else (start or 0.0),
        end_s=float(win.t[-1]) if win.t.size else (end or 0.0),
        n_samples=int(win.samples.size),
        decimated=env.decimated,
        t=env.t.tolist(),
        value=env.value.tolist(),
        min=env.min.tolist(),
        max=env.max.tolist(),
    )
