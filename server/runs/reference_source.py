"""What runs need to know about a stored rig reference: duration, envelope usage (peaks, checked
against the rig) and traceability (fit, recording), asked of the references and fits services.
The only place runs read a reference."""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy.orm import Session

from server.fits import service as fits
from server.references import service as references
from server.runs.limits import ReferencePeaks


@dataclass(frozen=True)
class ReferenceInfo:
    reference_id: int
    duration_s: float  # fade-in start to fade-out end [s]
    peaks: ReferencePeaks  # from the usage record the reference shaping computed on a dense grid
    fit_id: int | None  # the front fit (None for uploaded displacement tables)
    rear_fit_id: int | None  # the rear fit when it differs from the front's (None for a delayed front)
    recording_id: int | None  # the recording the (front) fit came from


def load_reference(session: Session, reference_id: int) -> ReferenceInfo:
    """NotFound (404) if there is no such reference; BadInput if its usage record is unusable."""
    ref = references.get_reference(session, reference_id)
    fit_id = ref.front_fit_id if ref.front_fit_id is not None else ref.rear_fit_id
    recording_id = fits.get_fit(session, fit_id).recording_id if fit_id is not None else None
    return ReferenceInfo(
        reference_id=ref.id,
        duration_s=float(ref.duration_s),
        peaks=ReferencePeaks.from_usage(ref.usage or {}),
        fit_id=fit_id,
        rear_fit_id=ref.rear_fit_id if ref.rear_fit_id != fit_id else None,
        recording_id=recording_id,
    )
