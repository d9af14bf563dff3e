"""REST endpoints for fits (thin): create and list per recording, read (optionally with overlay), delete."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Path, Query, Response

from server.db import SessionDep
from server.fits import service
from server.fits.schemas import FitCreate, FitList, FitRead
from server.references.schemas import MAX_ID, MAX_OFFSET

router = APIRouter(tags=["fits"])

Id = Annotated[int, Path(ge=1, le=MAX_ID)]


@router.post("/recordings/{recording_id}/fits", status_code=201, response_model=FitRead)
def create_fit(recording_id: Id, body: FitCreate, session: SessionDep) -> FitRead:
    """Fit one channel window: metrics, frequencies, cos/sin coefficients, spectra, R^2 vs K."""
    return service.to_read(session, service.create_fit(session, recording_id, body))


@router.get("/recordings/{recording_id}/fits", response_model=FitList)
def list_fits(
    recording_id: Id,
    session: SessionDep,
    channel: str | None = None,
    offset: int = Query(0, ge=0, le=MAX_OFFSET),
    limit: int = Query(50, ge=1, le=500),
) -> FitList:
    return service.list_fits(session, recording_id, offset=offset, limit=limit, channel=channel)


@router.get("/fits/{fit_id}", response_model=FitRead)
def read_fit(
    fit_id: Id,
    session: SessionDep,
    include: Literal["overlay"] | None = Query(None, description="overlay: measured vs fitted acceleration"),
    max_points: int = Query(service.DEFAULT_OVERLAY_POINTS, ge=2, le=service.MAX_OVERLAY_POINTS),
) -> FitRead:
    row = service.get_fit(session, fit_id)
    return service.to_read(session, row, overlay_points=max_points if include == "overlay" else None)


@router.delete("/fits/{fit_id}", status_code=204)
def delete_fit(fit_id: Id, session: SessionDep) -> Response:
    """409 while references are made from the fit."""
    service.delete_fit(session, fit_id)
    return Response(status_code=204)
