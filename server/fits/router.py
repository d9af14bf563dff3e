"""REST endpoints for fits (thin): create and list per recording, read (optionally with overlay), delete."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Query, Response

from server.db import SessionDep
from server.fits import service
from server.fits.schemas import FitCreate, FitList, FitRead
from server.ids import DbId, PageDep, Text

router = APIRouter(tags=["fits"])


@router.post("/recordings/{recording_id}/fits", status_code=201, response_model=FitRead)
def create_fit(recording_id: DbId, body: FitCreate, session: SessionDep) -> FitRead:
    """Fit one channel window: metrics, frequencies, cos/sin coefficients, spectra, R^2 vs K."""
    return service.to_read(session, service.create_fit(session, recording_id, body))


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
    row = service.get_fit(session, fit_id)
    return service.to_read(session, row, overlay_points=max_points if include == "overlay" else None)


@router.delete("/fits/{fit_id}", status_code=204)
def delete_fit(fit_id: DbId, session: SessionDep) -> Response:
    """409 while references are made from the fit."""
    service.delete_fit(session, fit_id)
    return Response(status_code=204)
