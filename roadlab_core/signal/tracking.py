"""Tracking-quality metrics of a run (the paper's Table 3 and more): pure functions on recorded arrays.

Per actuator: RMSE, max |e|, std(e), u_rms (Table 3, SI: m and V), RMSE relative to the
reference's RMS about its mean, the tracking frequency response (amplitude ratio and phase of
measured vs reference position, 0-25 Hz, from Welch cross-spectra), and the error histogram.
Used by `roadlab simulate`, the control benchmark and the server's run reports.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import csd, welch

from roadlab_core.wire.run_recording import ACTUATORS, RunRecording


@dataclass(frozen=True)
class TrackingMetrics:
    """Table-3 metrics of one actuator. e = x_ref - x_measured."""

    rmse_m: float
    max_error_m: float
    std_error_m: float
    mean_error_m: float
    u_rms_v: float
    reference_rms_m: float  # RMS of x_ref about its mean
    relative_rmse: float  # rmse_m / reference_rms_m (NaN for a constant reference)
    n_samples: int

    def to_dict(self) -> dict[str, float | int]:
        return asdict(self)


@dataclass(frozen=True)
class FrequencyResponse:
    """Measured / reference position transfer estimate at frequency_hz (N_f,)."""

    frequency_hz: NDArray[np.float64]
    amplitude_ratio: NDArray[np.float64]
    phase_deg: NDArray[np.float64]  # negative = measured lags the reference
    coherence: NDArray[np.float64]

    def to_dict(self) -> dict[str, list[float]]:
        return {k: np.asarray(v).tolist() for k, v in asdict(self).items()}


@dataclass(frozen=True)
class ErrorHistogram:
    edges_m: NDArray[np.float64]  # (B + 1,)
    counts: NDArray[np.int64]  # (B,)

    def to_dict(self) -> dict[str, list[float]]:
        return {"edges_m": self.edges_m.tolist(), "counts": self.counts.tolist()}


def tracking_metrics(ref_x_m: ArrayLike, x_m: ArrayLike, u_v: ArrayLike) -> TrackingMetrics:
    """Metrics of one actuator from (N,) reference, measured position [m] and command [V]."""
    r = np.asarray(ref_x_m, dtype=float)
    x = np.asarray(x_m, dtype=float)
    u = np.asarray(u_v, dtype=float)
    if not (r.ndim == 1 and r.shape == x.shape == u.shape):
        raise ValueError("ref_x_m, x_m and u_v must be 1-D arrays of equal length")
    if r.size == 0:
        raise ValueError("no samples")
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(x)) and np.all(np.isfinite(u))):
        raise ValueError("non-finite samples: the run did not produce valid data")
    e = r - x
    ref_rms = float(np.sqrt(np.mean((r - r.mean()) ** 2)))
    rmse = float(np.sqrt(np.mean(e**2)))
    return TrackingMetrics(
        rmse_m=rmse,
        max_error_m=float(np.max(np.abs(e))),
        std_error_m=float(np.std(e)),
        mean_error_m=float(np.mean(e)),
        u_rms_v=float(np.sqrt(np.mean(u**2))),
        reference_rms_m=ref_rms,
        relative_rmse=rmse / ref_rms if ref_rms > 0 else float("nan"),
        n_samples=int(r.size),
    )


def frequency_response(
    ref_x_m: ArrayLike,
    x_m: ArrayLike,
    rate_hz: float,
    f_max_hz: float = 25.0,
    segment_s: float = 2.0,
) -> FrequencyResponse:
    """H(f) = S_rx / S_rr (Welch, Hann, 50 % overlap) for 0 < f <= f_max_hz.

    segment_s sets the resolution (1 / segment_s Hz); it shrinks to the record length.
    """
    r = np.asarray(ref_x_m, dtype=float)
    x = np.asarray(x_m, dtype=float)
    if r.shape != x.shape or r.ndim != 1:
        raise ValueError("ref_x_m and x_m must be 1-D arrays of equal length")
    nper = int(min(r.size, max(16, round(segment_s * rate_hz))))
    r0 = r - r.mean()
    x0 = x - x.mean()
    f, s_rr = welch(r0, fs=rate_hz, nperseg=nper)
    _, s_xx = welch(x0, fs=rate_hz, nperseg=nper)
    _, s_rx = csd(r0, x0, fs=rate_hz, nperseg=nper)
    sel = (f > 0) & (f <= f_max_hz)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = s_rx[sel] / s_rr[sel]
        coh = np.abs(s_rx[sel]) ** 2 / (s_rr[sel] * s_xx[sel])
    return FrequencyResponse(
        frequency_hz=f[sel],
        amplitude_ratio=np.abs(h),
        phase_deg=np.degrees(np.angle(h)),
        coherence=np.nan_to_num(coh),
    )


def error_histogram(error_m: ArrayLike, bins: int = 41) -> ErrorHistogram:
    """Histogram of the tracking error, symmetric about 0, covering max |e|."""
    e = np.asarray(error_m, dtype=float)
    half = float(np.max(np.abs(e))) if e.size else 0.0
    half = half if half > 0 else 1e-9
    counts, edges = np.histogram(e, bins=bins, range=(-half, half))
    return ErrorHistogram(edges_m=edges, counts=counts.astype(np.int64))


def recording_metrics(recording: RunRecording, skip_s: float = 0.0) -> dict[str, TrackingMetrics]:
    """Table-3 metrics per actuator name ("front", "rear") of a run, ignoring the first skip_s."""
    sel = recording.t_s >= recording.t_s[0] + skip_s if recording.n else np.zeros(0, bool)
    return {
        name: tracking_metrics(recording.ref_x_m[sel, i], recording.x_m[sel, i], recording.u_v[sel, i])
        for i, name in enumerate(ACTUATORS)
    }


def recording_report(recording: RunRecording, rate_hz: float | None = None) -> dict[str, Any]:
    """Everything above for both actuators, as JSON-ready dicts."""
    rate = rate_hz or (1.0 / float(np.median(np.diff(recording.t_s))))
    out: dict[str, Any] = {}
    for i, name in enumerate(ACTUATORS):
        m = tracking_metrics(recording.ref_x_m[:, i], recording.x_m[:, i], recording.u_v[:, i])
        out[name] = {
            **m.to_dict(),
            "frequency_response": frequency_response(
                recording.ref_x_m[:, i], recording.x_m[:, i], rate
            ).to_dict(),
            "error_histogram": error_histogram(recording.error_m[:, i]).to_dict(),
        }
    return out
