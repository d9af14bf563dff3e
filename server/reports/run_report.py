"""A run's report from its recording: per-actuator Table 3, spectra, tracking response, estimates.

Pure functions (no web, no DB). Tracking metrics come from `roadlab_core.signal.tracking`; this module
adds the reference-vs-measured power spectra, the decimated parameter-estimate trajectories,
and the JSON packaging (NaN and inf become null so every backend can store it).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.signal import welch

from roadlab_core.json_safe import json_safe
from roadlab_core.signal.tracking import error_histogram, frequency_response, tracking_metrics
from roadlab_core.wire.run_recording import ACTUATORS, RunRecording

REPORT_SCHEMA = 1
SPECTRUM_F_MAX_HZ = 50.0  # spectra shown up to [Hz]
SPECTRUM_SEGMENT_S = 2.0  # Welch segment length: 0.5 Hz resolution [s]
MAX_TRAJECTORY_POINTS = 1000  # parameter-estimate trajectories are decimated to at most this (plots)
FINAL_ESTIMATE_FRACTION = 0.1  # "final" estimate = mean over the last 10 % of the run
MIN_SAMPLES = 16  # fewer valid samples: no metrics


def finite_prefix(recording: RunRecording) -> int:
    """Number of leading ticks where t, reference, position and command are all finite.

    A run that tripped on bad feedback ends with NaN samples; metrics use what came before.
    """
    if recording.n == 0:
        return 0
    ok = np.isfinite(recording.t_s)
    for arr in (recording.ref_x_m, recording.x_m, recording.u_v):
        ok &= np.isfinite(arr).all(axis=1)
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if bad.size else recording.n


def sample_rate_hz(t_s: NDArray[np.float64]) -> float:
    return float(1.0 / np.median(np.diff(t_s))) if t_s.size > 1 else math.nan


def power_spectra(ref_x_m: NDArray[np.float64], x_m: NDArray[np.float64], rate_hz: float) -> dict[str, Any]:
    """One-sided Welch PSDs [m^2/Hz] of reference and measured position (means removed), 0..50 Hz."""
    nper = int(min(ref_x_m.size, max(16, round(SPECTRUM_SEGMENT_S * rate_hz))))
    f, p_ref = welch(ref_x_m - ref_x_m.mean(), fs=rate_hz, nperseg=nper)
    _, p_meas = welch(x_m - x_m.mean(), fs=rate_hz, nperseg=nper)
    sel = f <= SPECTRUM_F_MAX_HZ
    return {"frequency_hz": f[sel], "reference_psd_m2_hz": p_ref[sel], "measured_psd_m2_hz": p_meas[sel]}


def _actuator_report(rec: RunRecording, i: int, n: int, rate_hz: float) -> dict[str, Any]:
    ref, x, u = rec.ref_x_m[:n, i], rec.x_m[:n, i], rec.u_v[:n, i]
    metrics = tracking_metrics(ref, x, u).to_dict()
    return {
        **metrics,
        "error_histogram": error_histogram(ref - x).to_dict(),
        "spectra": power_spectra(ref, x, rate_hz),
        "frequency_response": frequency_response(ref, x, rate_hz).to_dict(),
    }


def decimation_indices(n: int, max_points: int = MAX_TRAJECTORY_POINTS) -> NDArray[np.int64]:
    """Evenly strided indices into n samples, at most max_points of them, always with the last."""
    if n <= max_points:
        return np.arange(n)
    stride = math.ceil(n / (max_points - 1))
    idx = np.arange(0, n, stride)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def final_estimates(rec: RunRecording) -> dict[str, dict[str, float | None]]:
    """Per actuator and estimate name: mean of the finite values over the last 10 % of the run."""
    out: dict[str, dict[str, float | None]] = {}
    n = rec.n
    tail = slice(max(0, n - max(1, int(FINAL_ESTIMATE_FRACTION * n))), n)
    for i, act in enumerate(ACTUATORS):
        out[act] = {}
        for p, name in enumerate(rec.theta_names):
            values = rec.theta[tail, i, p]
            values = values[np.isfinite(values)]
            out[act][name] = float(values.mean()) if values.size else None
    return out


def parameter_trajectories(rec: RunRecording) -> dict[str, Any]:
    """Decimated theta (estimate / nominal) per actuator, with the true values of simulated rigs."""
    idx = decimation_indices(rec.n)
    return {
        "names": list(rec.theta_names),
        "unit": "1 (estimate / nominal)",
        "t_s": rec.t_s[idx],
        "estimates": {
            act: {name: rec.theta[idx, i, p] for p, name in enumerate(rec.theta_names)}
            for i, act in enumerate(ACTUATORS)
        },
        "true": {
            act: {name: rec.theta_true[i, p] for p, name in enumerate(rec.theta_names)}
            for i, act in enumerate(ACTUATORS)
        },
        "final": final_estimates(rec),
    }


def response_summary(rec: RunRecording, n: int) -> dict[str, dict[str, Any]]:
    """Per response channel over the first n (finite) samples: its unit, mean, rms and peak |value|."""
    out: dict[str, dict[str, Any]] = {}
    for c, (name, unit) in enumerate(zip(rec.response_names, rec.response_units, strict=True)):
        x = rec.response[:n, c]
        x = x[np.isfinite(x)]
        out[name] = {
            "unit": unit,
            "n": int(x.size),
            "mean": float(np.mean(x)) if x.size else None,
            "rms": float(np.sqrt(np.mean(x**2))) if x.size else None,
            "peak_abs": float(np.max(np.abs(x))) if x.size else None,
        }
    return out


def build_run_report(
    recording: RunRecording,
    *,
    status: str,
    reason: str | None,
    safety_events: list[dict[str, Any]],
    live_metrics: dict[str, Any],
) -> tuple[dict[str, Any], dict[str, Any]]:
    """(report, summary), both JSON-ready. The summary keeps Table 3 and final estimates only."""
    n = finite_prefix(recording)
    rate = sample_rate_hz(recording.t_s[:n])
    notes: list[str] = []
    actuators: dict[str, Any] | None = None
    if n < MIN_SAMPLES or not math.isfinite(rate) or rate <= 0:
        notes.append(f"no tracking metrics: only {n} valid samples were recorded")
    else:
        if n < recording.n:
            notes.append(f"metrics use the first {n} of {recording.n} samples (later samples are not finite)")
        actuators = {act: _actuator_report(recording, i, n, rate) for i, act in enumerate(ACTUATORS)}
    table3_keys = ("rmse_m", "max_error_m", "std_error_m", "u_rms_v", "relative_rmse", "mean_error_m")
    summary = {
        "status": status,
        "duration_s": float(recording.t_s[n - 1] - recording.t_s[0]) if n > 1 else 0.0,
        "table3": None
        if actuators is None
        else {act: {k: actuators[act][k] for k in table3_keys} for act in ACTUATORS},
        "final_estimates": final_estimates(recording),
        "safety_trips": [e.get("name") for e in safety_events],
    }
    report = {
        "schema": REPORT_SCHEMA,
        "status": status,
        "reason": reason,
        "n_samples": recording.n,
        "n_valid_samples": n,
        "rate_hz": rate,
        "duration_s": summary["duration_s"],
        "units": {
            "rmse_m": "m",
            "max_error_m": "m",
            "std_error_m": "m",
            "u_rms_v": "V",
            "relative_rmse": "1",
            "psd": "m^2/Hz",
            "phase_deg": "deg",
        },
        "actuators": actuators,
        "parameter_estimates": parameter_trajectories(recording),
        "response": response_summary(recording, n),
        "safety_events": safety_events,
        "live_metrics": live_metrics,
        "notes": notes,
    }
    return json_safe(report), json_safe(summary)
