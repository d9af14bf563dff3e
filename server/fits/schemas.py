"""Pydantic schemas of fits: create parameters, full read (coefficients, spectra, R^2 vs K, overlay), list."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from roadlab_core.signal.harmonic_fit import DEFAULT_K
from roadlab_core.signal.preprocess import DEFAULT_BAND_HZ, DEFAULT_FILTER_ORDER
from roadlab_core.signal.segmented import DEFAULT_OVERLAP_S, DEFAULT_WINDOW_S
from server.ids import Text


class FitCreate(BaseModel):
    """What to fit: a channel, a window (seconds from the first sample) and the fit parameters."""

    model_config = ConfigDict(extra="forbid")

    channel: Text = Field(min_length=1, max_length=200, description="channel name of the recording")
    start_s: float | None = Field(None, ge=0, description="window start, s from the first sample")
    end_s: float | None = Field(None, gt=0, description="window end, s from the first sample")
    k: int = Field(
        DEFAULT_K, ge=1, le=5000, description="frequencies (the maximum with target_r2; per segment)"
    )
    method: Literal["estimated", "fft-bins"] = "estimated"
    band_hz: tuple[float, float] | None = Field(
        DEFAULT_BAND_HZ, description="zero-phase band-pass and fit band [Hz]; null: no filter, full band"
    )
    filter_order: int = Field(DEFAULT_FILTER_ORDER, ge=1, le=12)
    detrend: Literal["linear", "constant"] | None = "linear"
    resample_hz: float | None = Field(None, gt=0, description="resample before fitting [Hz]")
    segmented: bool = Field(False, description="overlapping windows blended smoothly (long records)")
    window_s: float = Field(DEFAULT_WINDOW_S, gt=0, description="segment length [s]")
    overlap_s: float = Field(DEFAULT_OVERLAP_S, gt=0, description="segment blend [s]")
    target_r2: float | None = Field(None, gt=0, lt=1, description="smallest K (<= k) reaching this R^2")

    @model_validator(mode="after")
    def _consistent(self) -> FitCreate:
        if self.start_s is not None and self.end_s is not None and self.end_s <= self.start_s:
            raise ValueError(f"end_s ({self.end_s}) must be after start_s ({self.start_s})")
        if self.band_hz is not None and not 0 < self.band_hz[0] < self.band_hz[1]:
            raise ValueError(f"band_hz must satisfy 0 < low < high, got {list(self.band_hz)}")
        if self.target_r2 is not None and self.method != "estimated":
            raise ValueError("target_r2 needs method 'estimated'")
        return self


class FitSummary(BaseModel):
    """A fit without its arrays (lists)."""

    id: int
    recording_id: int
    channel_name: str
    unit: str
    start_s: float
    end_s: float
    sample_rate_hz: float
    n_samples: int
    method: str
    segmented: bool
    k: int
    r2: float
    rmse: float
    mae: float
    seconds: float
    parameters: dict[str, Any]
    created_at: datetime
    stale: dict[str, Any] | None = Field(
        None, description="set when the channel's unit was corrected after this fit: reason, units, factor"
    )


class Overlay(BaseModel):
    """Measured vs fitted acceleration on the fitted window, decimated (bucket mean, min, max)."""

    t_s: list[float]
    measured: list[float]
    measured_min: list[float]
    measured_max: list[float]
    fitted: list[float]
    fitted_min: list[float]
    fitted_max: list[float]
    decimated: bool


class FitRead(FitSummary):
    """Everything about a fit. For a segmented fit frequencies_hz / cos / sin are lists per segment."""

    preprocessing: list[dict[str, Any]]
    frequencies_hz: list[float] | list[list[float]]
    cos: list[float] | list[list[float]]
    sin: list[float] | list[list[float]]
    coefficients: list[dict[str, float]] = Field(
        description="per frequency (single series); empty if segmented"
    )
    spectrum: dict[str, Any] = Field(
        description="amplitude spectra on one axis: frequencies_hz, measured, fitted, residual (decimated, peak hold)"
    )
    r2_vs_k: list[float] | None
    segments: list[dict[str, Any]] | None = Field(
        None, description="segmented: window bounds and R^2 per segment"
    )
    clipping: dict[str, Any] | None
    model: dict[str, Any] = Field(description="the model, HarmonicSeries or SegmentedHarmonicModel to_dict()")
    overlay: Overlay | None = None


class FitList(BaseModel):
    items: list[FitSummary]
    total: int
    offset: int
    limit: int
