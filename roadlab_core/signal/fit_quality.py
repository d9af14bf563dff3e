"""Quality of a harmonic fit: time-domain metrics (Eq. 2-4), spectra, coefficient tables, R^2 vs K.

What the paper shows in Figures 3 and 4 and Table 1, as data:

* :func:`fit_metrics` - R^2, RMSE, MAE of measured vs fitted samples (Eq. 4, 2, 3).
* :func:`fit_spectra` - one-sided amplitude spectra of the measured signal, the fitted model
  and the residual on the same frequency axis (Hz), in the channel's unit (m/s^2 amplitude:
  a sinusoid of amplitude A on an FFT bin reads A), decimated for transport.
* :func:`coefficient_table` - per frequency: cosine and sine coefficients, amplitude, phase and
  the displacement amplitude of the doubly integrated harmonic.
* :func:`quality_report` - all of it for one fit, JSON-safe via ``to_dict()``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from roadlab_core.errors import InvalidInput
from roadlab_core.signal.harmonic import HarmonicSeries
from roadlab_core.signal.harmonic_fit import metrics

DEFAULT_MAX_SPECTRUM_POINTS = 1024  # transport size of each spectrum curve


class AccelerationModel(Protocol):
    def acceleration(self, t: ArrayLike, order: int = 0) -> NDArray[np.float64]: ...


@dataclass(frozen=True)
class FitMetrics:
    """R^2 (-), RMSE and MAE (channel unit, e.g. m/s^2) of a fit on its samples."""

    r2: float
    rmse: float
    mae: float

    def to_dict(self) -> dict[str, float]:
        return {"r2": self.r2, "rmse": self.rmse, "mae": self.mae}


@dataclass(frozen=True)
class FitSpectra:
    """Amplitude spectra on a common axis.

    frequencies_hz : (M,) float, Hz (the centre of each decimation group)
    measured, fitted, residual : (M,) float, one-sided amplitude in the channel's unit; with
        decimation each value is the largest bin of its group (peak hold, so lines survive)
    resolution_hz : 1/T of the underlying FFT; decimation : bins per group
    """

    frequencies_hz: NDArray[np.float64]
    measured: NDArray[np.float64]
    fitted: NDArray[np.float64]
    residual: NDArray[np.float64]
    resolution_hz: float
    decimation: int

    def to_dict(self) -> dict[str, Any]:
        return {
            "frequencies_hz": self.frequencies_hz.tolist(),
            "measured": self.measured.tolist(),
            "fitted": self.fitted.tolist(),
            "residual": self.residual.tolist(),
            "resolution_hz": self.resolution_hz,
            "decimation": self.decimation,
        }


@dataclass(frozen=True)
class CoefficientRow:
    """One harmonic: f (Hz), A (cos) and B (sin) coefficients and amplitude (channel unit), phase (rad),
    displacement amplitude (m for an m/s^2 channel: amplitude / (2 pi f)^2)."""

    frequency_hz: float
    cos: float
    sin: float
    amplitude: float
    phase_rad: float
    displacement_amplitude: float

    def to_dict(self) -> dict[str, float]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class FitQuality:
    metrics: FitMetrics
    spectra: FitSpectra
    coefficients: tuple[CoefficientRow, ...]
    r2_vs_k: NDArray[np.float64] | None

    def to_dict(self) -> dict[str, Any]:
        return {
            **self.metrics.to_dict(),
            "spectra": self.spectra.to_dict(),
            "coefficients": [row.to_dict() for row in self.coefficients],
            "r2_vs_k": None if self.r2_vs_k is None else self.r2_vs_k.tolist(),
        }


def fit_metrics(y: ArrayLike, fitted: ArrayLike) -> FitMetrics:
    """Eq. 2-4 on y (N,) and fitted (N,), same unit."""
    a, b = np.asarray(y, dtype=float), np.asarray(fitted, dtype=float)
    if a.shape != b.shape or a.ndim != 1 or a.size == 0:
        raise InvalidInput(
            f"measured and fitted must be equal-length 1-D arrays, got {a.shape} and {b.shape}"
        )
    return FitMetrics(*metrics(a, b))


def amplitude_spectrum(
    y: ArrayLike, sample_rate_hz: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(frequencies_hz (N//2+1,), amplitude) one-sided: 2|X_k|/N, DC (and Nyquist for even N) |X_k|/N."""
    x = np.asarray(y, dtype=float)
    n = x.size
    if n < 2:
        raise InvalidInput("a spectrum needs at least 2 samples")
    amp = np.abs(np.fft.rfft(x)) * (2.0 / n)
    amp[0] /= 2.0
    if n % 2 == 0:
        amp[-1] /= 2.0
    return np.asarray(np.fft.rfftfreq(n, d=1.0 / sample_rate_hz), dtype=float), amp


def fit_spectra(
    y: ArrayLike,
    fitted: ArrayLike,
    sample_rate_hz: float,
    *,
    max_points: int = DEFAULT_MAX_SPECTRUM_POINTS,
    f_max_hz: float | None = None,
) -> FitSpectra:
    """Measured, fitted and residual amplitude spectra up to f_max_hz (default Nyquist), <= max_points each."""
    a, b = np.asarray(y, dtype=float), np.asarray(fitted, dtype=float)
    if a.shape != b.shape:
        raise InvalidInput("measured and fitted must have the same length")
    if max_points < 2:
        raise InvalidInput("max_points must be at least 2")
    freqs, measured = amplitude_spectrum(a, sample_rate_hz)
    _, fit_amp = amplitude_spectrum(b, sample_rate_hz)
    _, res_amp = amplitude_spectrum(a - b, sample_rate_hz)
    if f_max_hz is not None:
        keep = freqs <= f_max_hz
        freqs, measured, fit_amp, res_amp = freqs[keep], measured[keep], fit_amp[keep], res_amp[keep]
    group = max(1, int(np.ceil(freqs.size / max_points)))
    return FitSpectra(
        frequencies_hz=_group(freqs, group, np.mean),
        measured=_group(measured, group, np.max),
        fitted=_group(fit_amp, group, np.max),
        residual=_group(res_amp, group, np.max),
        resolution_hz=sample_rate_hz / a.size,
        decimation=group,
    )


def coefficient_table(series: HarmonicSeries) -> tuple[CoefficientRow, ...]:
    """Rows sorted by frequency; phase is that of A cos + B sin = C cos(w t - phase)."""
    w = 2.0 * np.pi * series.frequencies_hz
    amp = series.amplitudes
    order = np.argsort(series.frequencies_hz)
    return tuple(
        CoefficientRow(
            frequency_hz=float(series.frequencies_hz[i]),
            cos=float(series.cos[i]),
            sin=float(series.sin[i]),
            amplitude=float(amp[i]),
            phase_rad=float(np.arctan2(series.sin[i], series.cos[i])),
            displacement_amplitude=float(amp[i] / w[i] ** 2),
        )
        for i in order
    )


def quality_report(
    t: ArrayLike,
    y: ArrayLike,
    model: AccelerationModel,
    *,
    series: HarmonicSeries | None = None,
    r2_vs_k: ArrayLike | None = None,
    max_points: int = DEFAULT_MAX_SPECTRUM_POINTS,
    f_max_hz: float | None = None,
) -> FitQuality:
    """Metrics, spectra, coefficient table and R^2 vs K of ``model`` (anything with acceleration(t)).

    t : (N,) s, uniform; y : (N,) measured, channel unit. ``series`` gives the coefficient
    table (defaults to ``model`` when it is a HarmonicSeries; empty for a segmented model).
    """
    tt, yy = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    if tt.ndim != 1 or tt.shape != yy.shape or tt.size < 2:
        raise InvalidInput("t and y must be equal-length 1-D arrays of at least 2 samples")
    fs = 1.0 / float(np.median(np.diff(tt)))
    fitted = model.acceleration(tt)
    if series is None and isinstance(model, HarmonicSeries):
        series = model
    return FitQuality(
        metrics=fit_metrics(yy, fitted),
        spectra=fit_spectra(yy, fitted, fs, max_points=max_points, f_max_hz=f_max_hz),
        coefficients=coefficient_table(series) if series is not None else (),
        r2_vs_k=None if r2_vs_k is None else np.asarray(r2_vs_k, dtype=float),
    )


def _group(values: NDArray[np.float64], size: int, reduce: Any) -> NDArray[np.float64]:
    if size == 1:
        return values.copy()
    m = values.size // size * size
    head = reduce(values[:m].reshape(-1, size), axis=1)
    if m == values.size:
        return np.asarray(head, dtype=float)
    return np.concatenate([head, [reduce(values[m:])]]).astype(float)
