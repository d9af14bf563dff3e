"""Fit logic: load a recording channel, preprocess (recorded steps), fit, judge, store; read with overlay."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sqlalchemy.orm import Session

from roadlab_core.signal.decimate import min_max_envelope
from roadlab_core.signal.fit_quality import quality_report
from roadlab_core.signal.harmonic_fit import HarmonicFit
from roadlab_core.signal.preprocess import Preprocessed, apply_steps, preprocess
from roadlab_core.signal.segmented import SegmentedFit, fit_model, model_from_dict
from server.errors import BadInput, Conflict, NotFound
from server.fits import repository
from server.fits.models import Fit
from server.fits.schemas import FitCreate, FitList, FitRead, FitSummary, Overlay
from server.kit.dependents import describe, foreign_key_dependents
from server.recordings import service as recordings
from server.recordings.resample import resample_uniform

MAX_SPECTRUM_POINTS = 1024  # per stored spectrum curve
DEFAULT_OVERLAY_POINTS = 2000  # buckets of the measured-vs-fitted overlay
MAX_OVERLAY_POINTS = 20_000


@dataclass(frozen=True)
class _Channel:
    """A channel on a uniform grid: samples (N,) SI, rate [Hz], unit, interpolated from irregular times?"""

    samples: NDArray[np.float64]
    rate_hz: float
    unit: str
    interpolated: bool


def check_inputs(session: Session, recording_id: int, body: FitCreate) -> None:
    """The cheap refusals of `create_fit` (404 unknown recording/channel), before a job is queued."""
    recordings.check_channel(session, recording_id, body.channel)


def _load(session: Session, recording_id: int, channel: str) -> _Channel:
    recordings.get_recording(session, recording_id)  # 404 for an unknown recording
    loaded = recordings.load_channel(session, recording_id, channel)  # 404 for an unknown channel
    samples, rate_hz, unit, time_s = loaded
    if time_s is None:
        return _Channel(np.asarray(samples, dtype=float), float(rate_hz), unit, False)
    uniform, rate, _start = resample_uniform(np.asarray(time_s), np.asarray(samples, dtype=float))
    return _Channel(np.asarray(uniform, dtype=float), float(rate), unit, True)


def _preprocess(ch: _Channel, body: FitCreate) -> Preprocessed:
    return preprocess(
        ch.samples,
        ch.rate_hz,
        band_hz=body.band_hz,
        filter_order=body.filter_order,
        detrend=body.detrend,
        resample_hz=body.resample_hz,
        start_s=body.start_s,
        end_s=body.end_s,
    )


def _fit(pre: Preprocessed, body: FitCreate) -> HarmonicFit | SegmentedFit:
    return fit_model(
        pre.time_s,
        pre.samples,
        k=body.k,
        method=body.method,
        band_hz=body.band_hz,
        segmented=body.segmented,
        window_s=body.window_s,
        overlap_s=body.overlap_s,
        target_r2=body.target_r2,
    )


def create_fit(session: Session, recording_id: int, body: FitCreate) -> Fit:
    """Fit a channel window and store it; 404 for an unknown recording/channel, 422 for bad parameters."""
    ch = _load(session, recording_id, body.channel)
    try:
        pre = _preprocess(ch, body)
        result = _fit(pre, body)
    except np.linalg.LinAlgError as exc:  # e.g. a band edge too close to 0 Hz for the filter design
        raise BadInput(
            f"the fit cannot be computed with these parameters ({exc}): check band_hz against the "
            f"record's {ch.rate_hz:g} Hz sample rate and the window length"
        ) from None
    t, y = pre.time_s, pre.samples
    if isinstance(result, SegmentedFit):
        model: Any = result.model
        quality = quality_report(t, y, model, max_points=MAX_SPECTRUM_POINTS)
        extra: dict[str, Any] = {
            "segments": [
                {"start_s": float(s), "end_s": float(e), "r2": f.r2, "k": f.k}
                for s, e, f in zip(result.model.starts_s, result.model.ends_s, result.fits, strict=True)
            ],
            "r2_vs_k": None,
        }
        k = result.k_total
    else:
        model = result.series
        quality = quality_report(t, y, model, r2_vs_k=result.r2_vs_k, max_points=MAX_SPECTRUM_POINTS)
        extra = {"segments": None, "r2_vs_k": result.r2_vs_k.tolist()}
        k = result.k
    q = quality.to_dict()
    parameters = body.model_dump(exclude={"channel"})
    parameters["band_hz"] = list(body.band_hz) if body.band_hz is not None else None
    parameters["interpolated_to_uniform"] = ch.interpolated
    if isinstance(result, HarmonicFit) and result.target_r2 is not None:
        parameters["reached_target"] = result.reached_target
    row = Fit(
        recording_id=recording_id,
        channel_name=body.channel,
        unit=ch.unit,
        start_s=float(pre.t0_s),
        end_s=float(pre.t0_s + pre.duration_s),
        sample_rate_hz=float(pre.sample_rate_hz),
        n_samples=int(pre.n),
        method=body.method,
        segmented=body.segmented,
        k=int(k),
        preprocessing=pre.steps_as_dicts(),
        parameters=parameters,
        model=model.to_dict(),
        r2=float(result.r2),
        rmse=float(result.rmse),
        mae=float(result.mae),
        quality={
            "spectra": q["spectra"],
            "coefficients": q["coefficients"],
            "clipping": None if pre.clipping is None else pre.clipping.to_dict(),
            **extra,
        },
        seconds=float(result.seconds),
    )
    return repository.add(session, row)


def get_fit(session: Session, fit_id: int) -> Fit:
    row = repository.get(session, fit_id)
    if row is None:
        raise NotFound(f"fit {fit_id} not found")
    return row


def list_fits(
    session: Session, recording_id: int, *, offset: int, limit: int, channel: str | None = None
) -> FitList:
    recordings.get_recording(session, recording_id)
    rows, total = repository.page(session, recording_id, offset=offset, limit=limit, channel=channel)
    return FitList(items=[to_summary(r) for r in rows], total=total, offset=offset, limit=limit)


def to_summary(row: Fit) -> FitSummary:
    return FitSummary.model_validate(row, from_attributes=True)


def to_read(session: Session, row: Fit, *, overlay_points: int | None = None) -> FitRead:
    """The full fit; with overlay_points, also measured vs fitted acceleration (replayed, decimated)."""
    model = row.model
    if model.get("kind") == "segmented":
        segs = model["segments"]
        freqs: Any = [s["frequencies_hz"] for s in segs]
        cos: Any = [s["cos"] for s in segs]
        sin: Any = [s["sin"] for s in segs]
    else:
        freqs, cos, sin = model["frequencies_hz"], model["cos"], model["sin"]
    q = row.quality
    return FitRead(
        **to_summary(row).model_dump(),
        preprocessing=row.preprocessing,
        frequencies_hz=freqs,
        cos=cos,
        sin=sin,
        coefficients=q.get("coefficients", []),
        spectrum=q.get("spectra", {}),
        r2_vs_k=q.get("r2_vs_k"),
        segments=q.get("segments"),
        clipping=q.get("clipping"),
        model=model,
        overlay=None if overlay_points is None else _overlay(session, row, overlay_points),
    )


def _overlay(session: Session, row: Fit, max_points: int) -> Overlay:
    if not 2 <= max_points <= MAX_OVERLAY_POINTS:
        raise BadInput(f"max_points must be in [2, {MAX_OVERLAY_POINTS}], got {max_points}")
    ch = _load(session, row.recording_id, row.channel_name)
    pre = apply_steps(ch.samples, ch.rate_hz, row.preprocessing)  # the recorded steps, replayed exactly
    fitted = model_from_dict(row.model).acceleration(pre.time_s)
    m = min_max_envelope(pre.time_s, pre.samples, max_points)
    f = min_max_envelope(pre.time_s, fitted, max_points)
    return Overlay(
        t_s=m.t.tolist(),
        measured=m.value.tolist(),
        measured_min=m.min.tolist(),
        measured_max=m.max.tolist(),
        fitted=f.value.tolist(),
        fitted_min=f.min.tolist(),
        fitted_max=f.max.tolist(),
        decimated=m.decimated,
    )


def delete_fit(session: Session, fit_id: int) -> None:
    """409 while references are made from this fit."""
    row = get_fit(session, fit_id)
    found = foreign_key_dependents(session, "fits", row.id)
    if found:
        raise Conflict(f"fit {row.id} is used by {describe(found)}; delete those first")
    repository.delete(session, row)


def mark_stale(session: Session, recording_id: int, channel_name: str, change: dict[str, object]) -> None:
    """Flag the fits of a channel whose unit was corrected: their coefficients came from the old values."""
    reason = (
        f"unit of {channel_name!r} changed from {change['from_unit'] or 'none'!s} to {change['to_unit']!s} "
        f"after this fit; fit again"
    )
    for fit in repository.of_channel(session, recording_id, channel_name):
        fit.quality = {**(fit.quality or {}), "stale": {"reason": reason, **change}}


def install() -> None:
    """Hear of unit corrections from recordings (app start)."""
    recordings.on_unit_change("fits", mark_stale)


# ---- the routes' use cases (each returns what the route answers) ------------------------------------


def create(session: Session, recording_id: int, body: FitCreate) -> FitRead:
    return to_read(session, create_fit(session, recording_id, body))


def read(session: Session, fit_id: int, *, overlay_points: int | None = None) -> FitRead:
    return to_read(session, get_fit(session, fit_id), overlay_points=overlay_points)
