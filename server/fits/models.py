"""ORM model of the fits domain: one harmonic (or segmented harmonic) fit of a recording channel window."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import JSON, Boolean, Float, ForeignKey, Integer, String
from sqlalchemy.orm import Mapped, mapped_column

from server.db import Base, UTCDateTime, utcnow


class Fit(Base):
    """A fitted model with everything needed to reproduce and judge it.

    start_s, end_s : fitted window, seconds from the record's first sample
    preprocessing : the recorded steps (``roadlab_core.signal.preprocess.PreprocessStep.to_dict()``)
    parameters : what was asked (k, method, band_hz, segmented, window_s, overlap_s, target_r2, ...)
    model : ``HarmonicSeries.to_dict()`` or ``SegmentedHarmonicModel.to_dict()`` (acceleration, channel SI unit)
    r2, rmse, mae : Eq. 4, 2, 3 on the fitted window (rmse, mae in ``unit``)
    quality : spectra (measured, fitted, residual; decimated), R^2 vs K, per-segment R^2, clipping
    """

    __tablename__ = "fits"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    recording_id: Mapped[int] = mapped_column(ForeignKey("recordings.id", ondelete="RESTRICT"), index=True)
    channel_name: Mapped[str] = mapped_column(String(200))
    unit: Mapped[str] = mapped_column(String(50))
    start_s: Mapped[float] = mapped_column(Float)
    end_s: Mapped[float] = mapped_column(Float)
    sample_rate_hz: Mapped[float] = mapped_column(Float)
    n_samples: Mapped[int] = mapped_column(Integer)
    method: Mapped[str] = mapped_column(String(16))
    segmented: Mapped[bool] = mapped_column(Boolean, default=False)
    k: Mapped[int] = mapped_column(Integer)  # frequencies in the model (all segments)
    preprocessing: Mapped[list[dict[str, Any]]] = mapped_column(JSON)
    parameters: Mapped[dict[str, Any]] = mapped_column(JSON)
    model: Mapped[dict[str, Any]] = mapped_column(JSON)
    r2: Mapped[float] = mapped_column(Float)
    rmse: Mapped[float] = mapped_column(Float)
    mae: Mapped[float] = mapped_column(Float)
    quality: Mapped[dict[str, Any]] = mapped_column(JSON)
    seconds: Mapped[float] = mapped_column(Float)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)

    @property
    def stale(self) -> dict[str, Any] | None:
        """Set when the channel's unit was corrected after the fit (reason, units, factor, time)."""
        value = (self.quality or {}).get("stale")
        return value if isinstance(value, dict) else None
