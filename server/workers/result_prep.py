"""The number crunching of a run-result upload, apart from the database: parse the npz (bounded by
ROADLAB_MAX_DECODED_BYTES), check a `completed` result, build the report, choose what to store.

Pure (no session), so a large upload can be prepared in a child process (`call_in_child`) while
the request thread holds nothing: server/workers/router.py decides which.
"""

from __future__ import annotations

import hashlib
import io
import zipfile
from dataclasses import dataclass
from typing import Any

import numpy as np

from roadlab_core.errors import TooLarge as CoreTooLarge
from roadlab_core.json_safe import json_safe
from roadlab_core.wire.run_recording import RunRecording
from server.config import get_settings
from server.errors import BadInput, TooLarge
from server.reports.run_report import build_run_report
from server.workers.schemas import ResultMeta

# Channels the supervisor checks every tick: a completed run has finite values in all of them.
_SUPERVISED_CHANNELS = ("ref_x_m", "x_m", "u_v")


@dataclass(frozen=True)
class Prepared:
    """What `submit_result` stores: the report, its summary, and the npz re-encoded (None: the
    upload is stored as sent, it is deflated already)."""

    report: dict[str, Any]
    summary: dict[str, Any]
    stored: bytes | None


def digest_of(recording: bytes) -> str:
    return hashlib.sha256(recording).hexdigest()


def completed_recording_problem(recording: RunRecording) -> str | None:
    """Why `recording` cannot be the result of a run that played its whole reference, or None.

    A failed or aborted run may end with non-finite samples (the broken transducer it tripped
    on is evidence worth keeping) or hold none at all (refused before it moved). A completed
    run recorded ticks, and finite ones: the supervisor trips on non-finite feedback or command.
    """
    if recording.n == 0:
        return (
            "a completed run must hold its recorded ticks, this one has none (N = 0); "
            "report failed or aborted with the reason"
        )
    for name in _SUPERVISED_CHANNELS:
        bad = np.flatnonzero(~np.isfinite(getattr(recording, name)).all(axis=1))
        if bad.size:
            k = int(bad[0])
            return (
                f"a completed run cannot hold non-finite samples: {name} at tick {k} "
                f"(t = {recording.t_s[k]:.6g} s); the supervisor trips on those, "
                "report failed with the trip"
            )
    return None


def _is_deflated_zip(data: bytes) -> bool:
    """True when every member of the npz is already deflate-compressed (store it as uploaded)."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            return all(info.compress_type == zipfile.ZIP_DEFLATED for info in z.infolist())
    except (zipfile.BadZipFile, OSError):
        return False


def prepare_result(data: bytes, meta: ResultMeta) -> Prepared:
    """Parse and check the uploaded recording and build its report; 413/422 with the reason."""
    try:
        recording = RunRecording.from_npz_bytes(data, get_settings().max_decoded_bytes)
    except CoreTooLarge as exc:
        raise TooLarge(f"recording: {exc}") from None
    except ValueError as exc:
        raise BadInput(f"recording: {exc}") from None
    if meta.status == "completed":
        problem = completed_recording_problem(recording)
        if problem:
            raise BadInput(f"recording: {problem}")
    report, summary = build_run_report(
        recording,
        status=meta.status,
        reason=meta.reason,
        safety_events=json_safe([e.model_dump() for e in meta.safety_events]),
        live_metrics=json_safe(meta.live_metrics),
    )
    return Prepared(report, summary, None if _is_deflated_zip(data) else recording.to_npz_bytes())
