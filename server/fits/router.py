"""REST endpoints for fits (thin): create and list per recording, read (optionally with overlay), delete."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Query, Request, Response
from fastapi.responses import JSONResponse

from server.audit import service as audit
from server.auth.deps import EngineerDep, ViewerDep
from server.db import SessionDep
from server.fits import service
from server.fits.schemas import FitCreate, FitList, FitRead
from server.ids import DbId, PageDep, Text
from server.jobs import service as jobs
from server.jobs.schemas import AsyncQuery, JobRead

router = APIRouter(tags=["fits"], dependencies=[ViewerDep])


@router.post(
    "/recordings/{recording_id}/fits",
    dependencies=[EngineerDep],
    status_code=201,
    response_model=FitRead,
    responses={202: {"model": JobRead, "description": "still computing (or ?async=true): poll the job"}},
)
async def create_fit(
    recording_id: DbId, body: FitCreate, request: Request, async_: AsyncQuery = False
) -> FitRead | JSONResponse:
    """Fit one channel window: metrics, frequencies, cos/sin coefficients, spectra, R^2 vs K.

    Computed as a background job (docs/jobs.md): 201 with the fit when it ends within
    ROADLAB_JOB_INLINE_WAIT_S, else (or with ?async=true) 202 with the job to poll."""
    params = {"recording_id": recording_id, "body": body.model_dump(mode="json")}
    return await jobs.run_as_job(  # type: ignore[no-any-return]
        request,
        "fit",
        params,
        service.read,
        precheck=lambda session: service.check_inputs(session, recording_id, body),
    )


@router.get("/recordings/{recording_id}/fits", response_model=FitList)
def list_fits(
    recording_id: DbId,
    session: SessionDep,
    page: PageDep,
    channel: Text | None = None,
) -> FitList:
    return service.list_fits(session, recording_id, offset=page.offset, limit=page.limit, channel=channel)


@router.get("/fits/{fit_id}", response_model=FitRead)
def read_fit(
    fit_id: DbId,
    session: SessionDep,
    include: Literal["overlay"] | None = Query(None, description="overlay: measured vs fitted acceleration"),
    max_points: int = Query(service.DEFAULT_OVERLAY_POINTS, ge=2, le=service.MAX_OVERLAY_POINTS),
) -> FitRead:
    return service.read(session, fit_id, overlay_points=max_points if include == "overlay" else None)


@router.delete("/fits/{fit_id}", dependencies=[EngineerDep], status_code=204)
def delete_fit(fit_id: DbId, request: Request, session: SessionDep) -> Response:
    """409 while references are made from the fit."""
    service.delete_fit(session, fit_id)
    audit.record_request(session, request, "fit.delete", "fit", fit_id)
    return Response(status_code=204)
