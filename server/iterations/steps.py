"""The step between a drive iteration's runs, computed in a job's child process (kind `drive_iteration_step`).

After the iteration is created, and after each of its runs completed, a job reads the finished
run's response, takes the next step with roadlab_core.iteration.plan (probe -> identification at
test level -> first drive -> updates, the FRF re-estimated with every pair) and queues the next
run on the rig, or stops. `compute` works on the job's read-only session and returns the write
that the job runner applies in the transaction marking the job succeeded, so a killed job stores
nothing; the write re-reads the iteration and stores nothing when it was aborted meanwhile.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sqlalchemy.orm import Session

from roadlab_core.errors import InvalidInput
from roadlab_core.iteration import DriveLimits, DriveStep, FrfEstimate, StopRules, drive_update, merge_frf
from roadlab_core.iteration.plan import (
    DRIVE_BANDWIDTH_HZ,
    IterationSettings,
    drive_limits,
    faded_target,
    first_drive,
    frf_from_npz,
    frf_to_npz,
    identification_noise,
    inverse_of,
    noise_frf,
    pair_frf,
    probe_noise,
    resample_target,
    test_level_rms,
)
from roadlab_core.iteration.update import score_response, stop_reason
from roadlab_core.loop_rate import LOOP_RATE_HZ
from roadlab_core.wire.run_recording import RunRecording
from server.db import utcnow
from server.errors import BadInput, DomainError
from server.iterations import repository
from server.iterations.models import ACTIVE_STATES, DriveIteration, DriveIterationStep
from server.recordings import service as recordings
from server.references import service as references
from server.runs import service as runs
from server.runs.schemas import ControllerSpec

TASK_KIND = "drive_iteration_step"
Progress = Callable[[float, str], None]


def core_settings(row: DriveIteration) -> IterationSettings:
    """The numerics' settings of a stored iteration (its `settings` JSON, `IterationSettingsIn` fields)."""
    s = row.settings
    lo, hi = float(s["band_low_hz"]), float(s["band_high_hz"])
    stop = StopRules(
        rms_error=float(s["rms_target"]),
        damage_tolerance=s.get("damage_tolerance"),
        peak_error=s.get("peak_tolerance"),
        psd_tolerance=s.get("psd_tolerance"),
        max_iterations=int(s["max_iterations"]),
    )
    return IterationSettings(
        channels=tuple(row.channel_map),
        band_hz=(lo, hi),
        noise_band_hz=(min(0.3, lo), min(max(40.0, 1.2 * hi), 450.0)),
        identification_s=float(s["identification_s"]),
        regularisation=float(s["regularisation"]),
        min_coherence=float(s["min_coherence"]),
        alpha=float(s["alpha"]),
        first_level=float(s["first_level"]),
        limit_share=float(s["limit_share"]),
        stop=stop,
        seed=int(s["seed"]),
    )


def planned_runs(row: DriveIteration) -> int:
    """Runs an iteration plays at most: probe, identification, first drive, every update."""
    return 3 + int(row.settings["max_iterations"])


def load_target(session: Session, row: DriveIteration) -> NDArray[np.float64]:
    """The target (N, p) [m/s^2] at the loop rate from the recording's mapped channels, faded in and
    out like the drives (`faded_target`); BadInput why not."""
    series = []
    for response, channel in row.channel_map.items():
        window = recordings.load_window(session, row.recording_id, channel, row.start_s, row.end_s)
        if window.channel.unit != "m/s^2":
            raise BadInput(
                f"recording channel {channel!r} is in {window.channel.unit!r}; {response} is an acceleration (m/s^2 or g)"
            )
        series.append((np.asarray(window.t, dtype=float), np.asarray(window.samples, dtype=float)))
    try:
        target = resample_target(series)
    except InvalidInput as exc:
        raise BadInput(f"the target of recording {row.recording_id}: {exc.detail}") from None
    return faded_target(target, core_settings(row).fade_s, LOOP_RATE_HZ)


def _npz(**arrays: NDArray[Any]) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]
    return buf.getvalue()


def _array(data: bytes | None, key: str) -> NDArray[np.float64]:
    if data is None:
        raise BadInput(f"the iteration's stored {key} is missing")
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        return np.asarray(z[key], dtype=float)


def run_response(session: Session, run_id: int, channels: tuple[str, ...], n: int) -> NDArray[np.float64]:
    """The completed run's response channels (n, p), aligned with its reference's start (zero-padded)."""
    result = runs.result_of(session, run_id)
    if result is None:
        raise BadInput(f"run {run_id} has no result")
    rec = RunRecording.from_npz_bytes(result.recording_npz)
    try:
        resp = np.stack([rec.response_channel(c) for c in channels], axis=1)
    except KeyError as exc:
        raise BadInput(f"run {run_id}: {exc.args[0]}") from None
    out = np.zeros((n, len(channels)))
    m = min(n, resp.shape[0])
    out[:m] = resp[:m]
    return out


@dataclass
class Outcome:
    """What a step decided: the next drive to play (with its step row) or the end; and the changes."""

    changes: dict[str, Any] = field(default_factory=dict)  # DriveIteration columns
    step_changes: dict[str, Any] = field(default_factory=dict)  # the finished step's columns
    next_kind: str | None = None
    next_drive: NDArray[np.float64] | None = None
    next_index: int | None = None
    next_fields: dict[str, Any] = field(default_factory=dict)
    final_index: int | None = None  # drive index whose reference becomes the final one


def compute(
    session: Session, iteration_id: int, run_id: int | None, progress: Progress
) -> Callable[[Session], int]:
    """The job's work: decide the next step on the read-only `session`; returns the store."""
    row = repository.get(session, iteration_id, with_arrays=True)
    if row is None or row.state not in ACTIVE_STATES:
        return lambda _s: iteration_id
    try:
        outcome = _decide(session, row, run_id, progress)
        reference = None
        if outcome.next_drive is not None:
            progress(0.8, "shaping the next drive's reference")
            mid = references.envelope_of_rig(session, row.rig_id).mid_stroke_m
            t = np.arange(outcome.next_drive.shape[0]) / LOOP_RATE_HZ
            label = outcome.next_kind if outcome.next_index is None else f"drive {outcome.next_index}"
            reference = references.drive_reference(
                session,
                t,
                mid + outcome.next_drive,
                name=f"drive iteration {row.id}: {label}",
                rig_id=row.rig_id,
                fade_s=core_settings(row).fade_s,
                bandwidth_hz=DRIVE_BANDWIDTH_HZ,
            )
    except (DomainError, InvalidInput) as exc:
        reason = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        return lambda s: _fail(s, iteration_id, reason)
    return lambda s: _store(s, iteration_id, run_id, outcome, reference)


def _decide(session: Session, row: DriveIteration, run_id: int | None, progress: Progress) -> Outcome:
    s = core_settings(row)
    rate = LOOP_RATE_HZ
    limits = drive_limits(references.envelope_of_rig(session, row.rig_id), s.limit_share)
    steps = list(repository.steps_of(session, row.id, with_arrays=True))
    out = Outcome()
    if not steps:
        progress(0.1, "reading the target")
        target = load_target(session, row)
        out.changes["target_npz"] = _npz(target=target)
        out.changes["state"] = "identifying"
        out.next_kind, out.next_drive = "probe", probe_noise(s, limits, rate)
        return out
    last = steps[-1]
    if run_id is None or last.run_id != run_id:
        raise BadInput(f"run {run_id} is not the iteration's current run ({last.run_id})")
    target = _array(row.target_npz, "target")
    drive = _array(last.drive_npz, "drive")
    progress(0.2, f"reading run {run_id}'s response")
    response = run_response(session, run_id, s.channels, drive.shape[0])
    out.step_changes["response_npz"] = _npz(response=response)
    if last.kind == "probe":
        progress(0.4, "the probe's FRF; the identification at test level")
        rms = test_level_rms(s, noise_frf(s, drive, response, rate), target, rate)
        out.next_kind, out.next_drive = (
            "identification",
            identification_noise(s, rms, s.seed + 1, limits, rate),
        )
        out.next_fields["noise_rms_m"] = [float(v) for v in rms]
        return out
    if last.kind == "identification":
        progress(0.4, "the FRF and its inverse; the first drive")
        frf = noise_frf(s, drive, response, rate)
        inverse = inverse_of(s, frf)
        out.changes.update(
            frf_npz=frf_to_npz(frf), state="iterating", identification=_identification(s, frf, last)
        )
        out.changes["identification"]["lines_corrected"] = inverse.active_lines
        step = first_drive(s, inverse, target, limits, rate)
        _next_drive(out, step, 0)
        return out
    return _after_drive(s, row, steps, drive, response, target, limits, out, progress)


def _identification(s: IterationSettings, frf: FrfEstimate, step: DriveIterationStep) -> dict[str, Any]:
    band = (frf.frequency_hz >= s.band_hz[0]) & (frf.frequency_hz <= s.band_hz[1])
    return {
        "noise_rms_m": step.noise_rms_m,
        "n_averages": frf.n_averages,
        "min_coherence_in_band": [float(c) for c in np.min(frf.coherence[band], axis=0)],
    }


def _next_drive(out: Outcome, step: DriveStep, index: int) -> None:
    out.next_kind, out.next_drive, out.next_index = "drive", step.drive, index
    out.next_fields.update(gain=float(step.gain), limited_by=step.limited_by)


def _after_drive(
    s: IterationSettings,
    row: DriveIteration,
    steps: list[DriveIterationStep],
    drive: NDArray[np.float64],
    response: NDArray[np.float64],
    target: NDArray[np.float64],
    limits: DriveLimits,
    out: Outcome,
    progress: Progress,
) -> Outcome:
    rate = LOOP_RATE_HZ
    progress(0.3, "scoring the response")
    scores = score_response(target, response, rate, s.channels, score_band_hz=s.band_hz)
    worst = max(c.rms_error for c in scores)
    out.step_changes.update(scores=[c.to_dict() for c in scores], worst_rms_error=float(worst))
    errors = [
        float(st.worst_rms_error) for st in steps if st.kind == "drive" and st.worst_rms_error is not None
    ]
    errors.append(float(worst))
    reason = stop_reason(errors, scores, s.stop)
    frf = frf_from_npz(row.frf_npz) if row.frf_npz is not None else None
    if frf is not None and s.refine:
        progress(0.5, "re-estimating the FRF with this run's pair")
        frf = merge_frf([frf, pair_frf(s, drive, response, rate)])
        out.changes["frf_npz"] = frf_to_npz(frf)
    if reason is not None:
        unmet = s.stop.unmet(scores)
        best = int(np.argmin(errors))
        out.changes.update(
            state="stopped" if unmet else "completed",
            stop_reason=reason,
            converged=not unmet,
            unmet=unmet,
            best_index=best,
            message=reason,
            finished_at=utcnow(),
        )
        out.final_index = best
        return out
    if frf is None:
        raise BadInput("the iteration has no FRF")
    progress(0.6, "the drive update")
    step = drive_update(drive, target, response, inverse_of(s, frf), rate, alpha=s.alpha, limits=limits)
    _next_drive(out, step, len(errors))
    return out


def _fail(session: Session, iteration_id: int, reason: str) -> int:
    row = repository.get(session, iteration_id, for_update=True)
    if row is not None and row.state in ACTIVE_STATES:
        row.state, row.stop_reason, row.message = "failed", reason, reason[:500]
        row.finished_at, row.job_id = utcnow(), None
    return iteration_id


def _store(
    session: Session, iteration_id: int, run_id: int | None, outcome: Outcome, reference: Any | None
) -> int:
    row = repository.get(session, iteration_id, for_update=True)
    if row is None or row.state not in ACTIVE_STATES:  # aborted (or deleted) meanwhile: nothing to store
        return iteration_id
    steps = list(repository.steps_of(session, row.id))
    if run_id is not None and steps:
        for key, value in outcome.step_changes.items():
            setattr(steps[-1], key, value)
    for key, value in outcome.changes.items():
        setattr(row, key, value)
    row.job_id = None
    if outcome.final_index is not None:
        final = next(st for st in steps if st.kind == "drive" and st.drive_index == outcome.final_index)
        row.final_reference_id = final.reference_id
    if reference is not None and outcome.next_drive is not None:
        session.add(reference)
        session.flush()
        try:
            run = runs.queue_run(
                session,
                rig_id=row.rig_id,
                reference_id=reference.id,
                controller=ControllerSpec(kind=row.controller_kind, gains=row.gains),  # type: ignore[arg-type]
                created_by=row.created_by,
            )
        except DomainError as exc:
            reason = f"the {outcome.next_kind} cannot run on the rig: {exc.detail}"
            row.state, row.stop_reason, row.message, row.finished_at = (
                "failed",
                reason,
                reason[:500],
                utcnow(),
            )
            return iteration_id
        session.add(
            DriveIterationStep(
                iteration_id=row.id,
                position=len(steps),
                kind=outcome.next_kind,
                drive_index=outcome.next_index,
                reference_id=reference.id,
                run_id=run.id,
                drive_npz=_npz(drive=outcome.next_drive),
                created_at=utcnow(),
                **outcome.next_fields,
            )
        )
        label = outcome.next_kind if outcome.next_index is None else f"drive {outcome.next_index}"
        row.message = f"{label}: run {run.id} queued"
    session.flush()
    return iteration_id
