"""Report assembly from stored results: run report, channel downloads, campaign report."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from server.campaigns import scheduler
from server.campaigns.service import get_campaign
from server.campaigns.service import to_read as campaign_read
from server.errors import NotFound
from server.reports.campaign_report import RunSummary, build_campaign_report
from server.reports.run_report import build_run_report, json_safe
from server.runs.models import Run, RunResult
from server.runs.service import get_run
from server.runs.service import to_read as run_read
from server.signal.run_recording import RunRecording
from server.workers.schemas import ResultMeta


def compute_run_report(recording: RunRecording, meta: ResultMeta) -> tuple[dict[str, Any], dict[str, Any]]:
    return build_run_report(
        recording,
        status=meta.status,
        reason=meta.reason,
        safety_events=json_safe([e.model_dump() for e in meta.safety_events]),
        live_metrics=json_safe(meta.live_metrics),
    )


def _result(session: Session, run: Run) -> RunResult:
    result = session.get(RunResult, run.id)
    if result is None:
        raise NotFound(f"run {run.id} has no result yet (it is {run.state})")
    return result


def run_report(session: Session, run_id: int) -> dict[str, Any]:
    """The stored report with the run's state, timestamps and traceability."""
    run = get_run(session, run_id)
    result = _result(session, run)
    read = run_read(run, result=True)
    return {
        "run": read.model_dump(mode="json"),
        "traceability": read.traceability.model_dump(mode="json"),
        "uploaded_at": result.uploaded_at.isoformat(),
        "recording_bytes": result.recording_bytes,
        **result.report,
    }


def run_recording(session: Session, run_id: int) -> tuple[Run, RunRecording]:
    run = get_run(session, run_id)
    return run, RunRecording.from_npz_bytes(_result(session, run).recording_npz)


def campaign_report(session: Session, campaign_id: int) -> dict[str, Any]:
    campaign = get_campaign(session, campaign_id)
    read = campaign_read(session, campaign)
    runs = session.execute(select(Run).where(Run.campaign_id == campaign.id).order_by(Run.id)).scalars().all()
    results = {
        run_id: summary
        for run_id, summary in session.execute(
            select(RunResult.run_id, RunResult.summary).where(RunResult.run_id.in_([run.id for run in runs]))
        ).all()
    }
    positions = {b.id: b.position for b in scheduler.blocks_of(session, campaign.id)}
    summaries = [
        RunSummary(
            run_id=run.id,
            block_position=positions.get(run.block_id) if run.block_id is not None else None,
            repetition=run.repetition,
            attempt=run.attempt,
            state=run.state,
            terminal_reason=run.terminal_reason,
            started_at=run.started_at,
            finished_at=run.finished_at,
            summary=results.get(run.id),
        )
        for run in runs
    ]
    return json_safe({"campaign": read.model_dump(mode="json"), **build_campaign_report(summaries)})
