"""What each job kind computes, run in the job's child process (never in a request thread).

A task reads what it needs through a *compute session*: read-only (on SQLite it never takes the
write lock) and with writes held back. The domain's own service function runs unchanged; the rows
it adds are stored afterwards in one short write transaction, together with the job's success
(server/jobs/runner.py), so a killed or failed job leaves no half-written record.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

import server.models  # noqa: F401  (every table on Base.metadata: a task may store rows of any domain, e.g. runs)
from server.errors import BadInput
from server.fits import service as fits_service
from server.fits.schemas import FitCreate
from server.iterations import steps as iteration_steps
from server.recordings import service as recordings_service
from server.recordings.schemas import RecordingCreate
from server.references import service as references_service
from server.references.schemas import EnvelopeOverrides, ReferenceCreate, ShapingFields

Progress = Callable[[float, str], None]


@dataclass(frozen=True)
class TaskOutput:
    """The new row (pending, not yet stored) and the URL template of its resource."""

    row: Any  # None: the task stores no record, only `result` on its job (e.g. a preview)
    url: str  # with {id}
    result: dict[str, Any] | None = None
    # stores the task's rows itself (in the transaction that marks the job succeeded); returns the new id
    write: Callable[[Session], int] | None = None


def fit(session: Session, params: dict[str, Any], input_path: Path | None, progress: Progress) -> TaskOutput:

    body = FitCreate.model_validate(params["body"])
    progress(0.05, f"fitting channel {body.channel} with k = {body.k}")
    row = fits_service.create_fit(session, int(params["recording_id"]), body)
    return TaskOutput(row, "/api/fits/{id}")


def reference_from_fits(
    session: Session, params: dict[str, Any], input_path: Path | None, progress: Progress
) -> TaskOutput:

    body = ReferenceCreate.model_validate(params["body"])
    progress(0.05, "shaping the reference from its fits")
    return TaskOutput(
        references_service.create_from_fits(session, body, count_damage=True), "/api/references/{id}"
    )


def reference_preview(
    session: Session, params: dict[str, Any], input_path: Path | None, progress: Progress
) -> TaskOutput:

    body = ReferenceCreate.model_validate(params["body"])
    progress(0.05, "shaping the reference (a preview: nothing is stored)")
    preview = references_service.preview_from_fits(session, body)
    return TaskOutput(None, "", result={"preview": preview})


def reference_upload(
    session: Session, params: dict[str, Any], input_path: Path | None, progress: Progress
) -> TaskOutput:

    assert input_path is not None
    data = input_path.read_bytes()
    progress(0.05, f"reading {len(data)} bytes of displacement table")
    try:
        read = references_service.upload(
            session,
            data,
            filename=params.get("filename"),
            name=params.get("name"),
            shaping=ShapingFields.model_validate(params["shaping"]),
            envelope=EnvelopeOverrides.model_validate(params["envelope"]),
            rig_id=params.get("rig_id"),
            bandwidth_hz=float(params["bandwidth_hz"]),
        )
    except UnicodeDecodeError:
        raise BadInput("the displacement file is not UTF-8 text (expected a CSV)") from None
    del read  # built from the provisional id; the stored row gets its real one
    return TaskOutput(_only_new(session), "/api/references/{id}")


def recording_upload(
    session: Session, params: dict[str, Any], input_path: Path | None, progress: Progress
) -> TaskOutput:

    assert input_path is not None
    meta = RecordingCreate.model_validate(params["meta"])
    with open(input_path, "rb") as fh:
        prepared = recordings_service.prepare_upload(
            fh, params["filename"], meta, params["sha256"], int(params["size_bytes"]), progress
        )
    return TaskOutput(None, "/api/recordings/{id}", write=lambda s: prepared.store(s).id)


def recording_resample(
    session: Session, params: dict[str, Any], input_path: Path | None, progress: Progress
) -> TaskOutput:

    prepared = recordings_service.prepare_resample(
        session, int(params["recording_id"]), params.get("rate_hz"), params.get("name"), progress
    )
    return TaskOutput(None, "/api/recordings/{id}", write=lambda s: prepared.store(s).id)


def drive_iteration_step(
    session: Session, params: dict[str, Any], input_path: Path | None, progress: Progress
) -> TaskOutput:

    run_id = params.get("run_id")
    write = iteration_steps.compute(
        session, int(params["iteration_id"]), None if run_id is None else int(run_id), progress
    )
    return TaskOutput(None, "/api/iterations/{id}", write=write)


def _only_new(session: Session) -> Any:
    (row,) = list(session.new)
    return row


TASKS: dict[str, Callable[[Session, dict[str, Any], Path | None, Progress], TaskOutput]] = {
    "fit": fit,
    "reference_from_fits": reference_from_fits,
    "reference_upload": reference_upload,
    "reference_preview": reference_preview,
    "recording_upload": recording_upload,
    "recording_resample": recording_resample,
    iteration_steps.TASK_KIND: drive_iteration_step,
}
