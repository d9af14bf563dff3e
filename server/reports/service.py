"""Report assembly from stored results: run report, channel downloads, campaign report.

A run's report is built from plain values (`run_report.build_run_report`: a recording, a
status, lists and dicts) when the workers domain stores the result, so reports know nothing
of the worker protocol's schemas.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from sqlalchemy.orm import Session

from roadlab_core.json_safe import json_safe
from roadlab_core.wire.run_recording import RunRecording
from server.campaigns import service as campaigns
from server.errors import NotFound
from server.kit.download import Download
from server.reports.campaign_report import RunSummary, build_campaign_report
from server.reports.channels import recording_csv, recording_rpc3
from server.runs import service as runs

if TYPE_CHECKING:
    from server.runs.models import Run, RunResult


def _result(session: Session, run: Run) -> RunResult:
    result = runs.result_of(session, run.id)
    if result is None:
        raise NotFound(f"run {run.id} has no result yet (it is {run.state})")
    return result


def run_report(session: Session, run_id: int) -> dict[str, Any]:
    """The stored report with the run's state, timestamps and traceability."""
    run = runs.get_run(session, run_id)
    result = _result(session, run)
    read = runs.to_read(run, result=True)
    return {
        "run": read.model_dump(mode="json"),
        "traceability": read.traceability.model_dump(mode="json"),
        "uploaded_at": result.uploaded_at.isoformat(),
        "recording_bytes": result.recording_bytes,
        **result.report,
    }


def run_recording(session: Session, run_id: int) -> tuple[Run, RunRecording]:
    run = runs.get_run(session, run_id)
    return run, RunRecording.from_npz_bytes(_result(session, run).recording_npz)


def run_channels(session: Session, run_id: int, format: str) -> Download:
    """The run's recorded channels as CSV (streamed) or RPC III."""
    run, recording = run_recording(session, run_id)
    if format == "csv":
        return Download(recording_csv(recording), "text/csv", f"run-{run.id}.csv")
    path = recording_rpc3(recording)
    try:
        data = path.read_bytes()
    finally:
        path.unlink(missing_ok=True)
    return Download(data, "application/octet-stream", f"run-{run.id}.rsp")


def campaign_report(session: Session, campaign_id: int) -> dict[str, Any]:
    campaign = campaigns.get_campaign(session, campaign_id)
    read = campaigns.to_read(session, campaign)
    run_rows = runs.runs_of_campaign(session, campaign.id)
    results = runs.results_of(session, [run.id for run in run_rows])
    positions = campaigns.block_positions(session, campaign.id)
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
            summary=results[run.id].summary if run.id in results else None,
        )
        for run in run_rows
    ]
    return json_safe({"campaign": read.model_dump(mode="json"), **build_campaign_report(summaries)})
