"""What runs need to know about a stored rig reference (`rig_references`): duration, envelope usage
(peaks, checked against the rig) and traceability (fit, recording). The only place runs read it."""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import select
from sqlalchemy.orm import Session

from server.errors import NotFound
from server.fits.models import Fit
from server.references.models import RigReference
from server.runs.limits import ReferencePeaks


@dataclass(frozen=True)
class ReferenceInfo:
    reference_id: int
    duration_s: float  # fade-in start to fade-out end [s]
    peaks: ReferencePeaks  # from the usage record H3 computed on a dense grid when shaping
    fit_id: int | None  # the front fit (None for uploaded displacement tables)
    rear_fit_id: int | None  # the rear fit when it differs from the front's (None for a delayed front)
    recording_id: int | None  # the recording the (front) fit came from


def load_reference(session: Session, reference_id: int) -> ReferenceInfo:
    """NotFound (404) if there is no such reference; BadInput if its usage record is unusable."""
    ref = session.get(RigReference, reference_id)
    if ref is None:
        raise NotFound(f"reference {reference_id} not found")
    fit_id = ref.front_fit_id if ref.front_fit_id is not None else ref.rear_fit_id
    recording_id = (
        session.execute(select(Fit.recording_id).where(Fit.id == fit_id)).scalar_one_or_none()
        if fit_id is not None
        else None
    )
    return ReferenceInfo(
        reference_id=ref.id,
        duration_s=float(ref.duration_s),
        peaks=ReferencePeaks.from_usage(ref.usage or {}),
        fit_id=fit_id,
        rear_fit_id=ref.rear_fit_id if ref.rear_fit_id != fit_id else None,
        recording_id=recording_id,
    )
