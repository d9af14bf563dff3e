"""HTTP routes of reports: run report, channel downloads (CSV, RPC III), campaign report."""

from __future__ import annotations

from typing import Any, Literal

from fastapi import APIRouter, Query, Response

from server.auth.deps import ViewerDep
from server.db import SessionDep
from server.errors import DomainError
from server.fatigue import service as fatigue
from server.ids import DbId
from server.jobs.child import call_in_child
from server.kit.download import download_response
from server.reports import service

router = APIRouter(tags=["reports"], dependencies=[ViewerDep])


@router.get("/runs/{run_id}/report")
def run_report(run_id: DbId, session: SessionDep) -> dict[str, Any]:
    """Per actuator Table 3 (rmse_m, max_error_m, std_error_m, u_rms_v) + relative RMSE, error
    histogram, spectra, tracking amplitude/phase vs frequency; parameter estimates; safety events;
    `damage`: rainflow pseudo-damage at k = 3, 5, 8 of the measured piston motion (against the
    commanded) and of every response channel (stored with the result; see docs/fatigue.md)."""
    report = service.run_report(session, run_id)
    try:
        damage = fatigue.default_damage(session, "run", run_id)
    except DomainError as exc:  # the report stands without it
        damage = {"error": f"the damage could not be counted: {exc.detail}"}
    return {**report, "damage": damage}


@router.get(
    "/runs/{run_id}/channels",
    response_class=Response,
    responses={200: {"content": {"text/csv": {}, "application/octet-stream": {}}}},
)
def run_channels(
    run_id: DbId, session: SessionDep, format: Literal["csv", "rpc3"] = Query("csv")
) -> Response:
    """Recorded channels (reference, positions, pressures, commands, errors, estimates), SI units."""
    return download_response(service.run_channels(session, run_id, format))


@router.get("/campaigns/{campaign_id}/report")
def campaign_report(campaign_id: DbId, session: SessionDep) -> dict[str, Any]:
    """Blocks and runs with metrics per repetition, drift per 100 runs, totals; `damage`: per block and
    channel the pseudo-damage accumulated by the completed runs against the target, `behind_plan`."""
    report = service.campaign_report(session, campaign_id)
    damage, pending = call_in_child(
        fatigue.campaign_report_damage_in_child, campaign_id, what="the campaign's damage"
    )
    fatigue.keep_pending(session, pending)
    return {**report, "damage": damage}
