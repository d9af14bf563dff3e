"""HTTP routes of reports: run report, channel downloads (CSV, RPC III), campaign report."""

from __future__ import annotations

from typing import Any, Literal

from fastapi import APIRouter, Query, Response
from fastapi.responses import StreamingResponse

from server.db import SessionDep
from server.ids import DbId
from server.reports import service
from server.reports.channels import recording_csv, recording_rpc3

router = APIRouter(tags=["reports"])


@router.get("/runs/{run_id}/report")
def run_report(run_id: DbId, session: SessionDep) -> dict[str, Any]:
    """Per actuator Table 3 (rmse_m, max_error_m, std_error_m, u_rms_v) + relative RMSE, error
    histogram, spectra, tracking amplitude/phase vs frequency; parameter estimates; safety events."""
    return service.run_report(session, run_id)


@router.get(
    "/runs/{run_id}/channels",
    response_class=Response,
    responses={200: {"content": {"text/csv": {}, "application/octet-stream": {}}}},
)
def run_channels(
    run_id: DbId, session: SessionDep, format: Literal["csv", "rpc3"] = Query("csv")
) -> Response:
    """Recorded channels (reference, positions, pressures, commands, errors, estimates), SI units."""
    run, recording = service.run_recording(session, run_id)
    if format == "csv":
        return StreamingResponse(
            recording_csv(recording),
            media_type="text/csv",
            headers={"Content-Disposition": f'attachment; filename="run-{run.id}.csv"'},
        )
    path = recording_rpc3(recording)
    try:
        data = path.read_bytes()
    finally:
        path.unlink(missing_ok=True)
    return Response(
        data,
        media_type="application/octet-stream",
        headers={"Content-Disposition": f'attachment; filename="run-{run.id}.rsp"'},
    )


@router.get("/campaigns/{campaign_id}/report")
def campaign_report(campaign_id: DbId, session: SessionDep) -> dict[str, Any]:
    """Blocks and runs with metrics per repetition, drift per 100 runs, totals."""
    return service.campaign_report(session, campaign_id)
