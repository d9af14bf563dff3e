"""How close a rig response is to its target, per channel: RMS, TRAC, Sprague-Geers, PSD per band, pseudo-damage.

All functions take the target r (field, "measured" in Sprague-Geers' terms) and the rig
response y ("computed") sampled alike on the same time base; sums stand for the integrals
(uniform sampling, so dt cancels).

- relative RMS error: rms(y - r) / rms(r)
- TRAC (time response assurance criterion): (r . y)^2 / ((r . r)(y . y)), 1 for any y = c r;
  blind to amplitude, so it is reported with the RMS ratio rms(y) / rms(r)
- Sprague-Geers (2004): M = sqrt(sum y^2 / sum r^2) - 1, P = arccos(sum r y / sqrt(sum r^2 sum y^2)) / pi,
  C = sqrt(M^2 + P^2)
- in a band (score_channel's `band_hz`: the band the iteration corrects): the RMS error and ratio,
  TRAC and Sprague-Geers of r and y brick-wall band-passed alike (zero phase, FFT), as drive
  iteration tools score them, since content outside the corrected band is not the drive's to fix;
  the full-band RMS error is reported beside them (rms_error_full_band)
- PSD ratio per band: integral of Welch PSD(y) / PSD(r) over each band (power ratio)
- pseudo-damage ratio per slope k: D_k(y) / D_k(r), both rainflow-counted on one class grid
  (roadlab_core.fatigue)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal

from roadlab_core.errors import InvalidInput
from roadlab_core.fatigue import CountSettings, channel_damage, k_key

DEFAULT_BANDS_HZ: tuple[tuple[float, float], ...] = (
    (0.5, 2.0),
    (2.0, 5.0),
    (5.0, 10.0),
    (10.0, 20.0),
    (20.0, 40.0),
)
DEFAULT_DAMAGE_SLOPES: tuple[float, ...] = (3.0, 5.0, 8.0)
DAMAGE_CLASSES = (
    512  # rainflow classes over the common span of target and response (0.2 %; 1000 costs 3x the time)
)


def _pair(target: ArrayLike, response: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    r = np.asarray(target, dtype=float)
    y = np.asarray(response, dtype=float)
    if r.shape != y.shape or r.ndim != 1 or r.size < 2:
        raise InvalidInput(
            f"target and response must be (N,) arrays of one length >= 2, got {r.shape} and {y.shape}"
        )
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(y))):
        raise InvalidInput("target and response must be finite")
    return r, y


def band_passed(x: NDArray[np.float64], rate_hz: float, band_hz: tuple[float, float]) -> NDArray[np.float64]:
    """x with every FFT line outside [low, high] Hz zeroed (zero phase; the record taken as one period)."""
    spectrum = np.fft.rfft(x)
    f = np.fft.rfftfreq(x.size, 1.0 / rate_hz)
    spectrum[(f < band_hz[0]) | (f > band_hz[1])] = 0.0
    return np.fft.irfft(spectrum, x.size)


def _rms(x: NDArray[np.float64]) -> float:
    return float(np.sqrt(np.mean(x * x)))


def relative_rms_error(target: ArrayLike, response: ArrayLike) -> float:
    """rms(response - target) / rms(target) [1]; inf for a silent target."""
    r, y = _pair(target, response)
    ref = _rms(r)
    return _rms(y - r) / ref if ref > 0 else math.inf


def rms_ratio(target: ArrayLike, response: ArrayLike) -> float:
    """rms(response) / rms(target) [1]."""
    r, y = _pair(target, response)
    ref = _rms(r)
    return _rms(y) / ref if ref > 0 else math.inf


def trac(target: ArrayLike, response: ArrayLike) -> float:
    """Time response assurance criterion (r . y)^2 / ((r . r)(y . y)) in [0, 1]; 0 if either is silent."""
    r, y = _pair(target, response)
    den = float(np.dot(r, r) * np.dot(y, y))
    return float(np.dot(r, y)) ** 2 / den if den > 0 else 0.0


@dataclass(frozen=True)
class SpragueGeers:
    """Sprague-Geers magnitude M, phase P and comprehensive C error of a computed signal against a measured one."""

    magnitude: float
    phase: float
    comprehensive: float


def sprague_geers(measured: ArrayLike, computed: ArrayLike) -> SpragueGeers:
    """Sprague & Geers (2004) M, P, C; measured = the target, computed = the rig response."""
    r, y = _pair(measured, computed)
    rr, yy, ry = float(np.dot(r, r)), float(np.dot(y, y)), float(np.dot(r, y))
    if rr <= 0 or yy <= 0:
        raise InvalidInput("Sprague-Geers needs two signals that are not identically zero")
    m = math.sqrt(yy / rr) - 1.0
    p = math.acos(max(-1.0, min(1.0, ry / math.sqrt(rr * yy)))) / math.pi
    return SpragueGeers(m, p, math.hypot(m, p))


def psd_band_ratios(
    target: ArrayLike,
    response: ArrayLike,
    rate_hz: float,
    bands_hz: Sequence[tuple[float, float]] = DEFAULT_BANDS_HZ,
    segment_s: float = 2.0,
) -> list[float | None]:
    """Power of the response over the target's in each band (Welch PSD, Hann, 50 % overlap); None for a
    band the target has no power in or the record cannot resolve."""
    r, y = _pair(target, response)
    nper = max(8, min(r.size, int(round(segment_s * rate_hz))))
    f, pr = signal.welch(r, fs=rate_hz, nperseg=nper)
    _, py = signal.welch(y, fs=rate_hz, nperseg=nper)
    out: list[float | None] = []
    for lo, hi in bands_hz:
        sel = (f >= lo) & (f < hi)
        num, den = float(np.sum(py[sel])), float(np.sum(pr[sel]))
        out.append(num / den if sel.any() and den > 0 else None)
    return out


def damage_ratios(
    target: ArrayLike, response: ArrayLike, slopes: Sequence[float] = DEFAULT_DAMAGE_SLOPES
) -> dict[str, float | None]:
    """Pseudo-damage D_k(response) / D_k(target) per slope (k_key(k) -> ratio), one class grid for both."""
    r, y = _pair(target, response)
    lo = float(min(r.min(), y.min()))
    hi = float(max(r.max(), y.max()))
    if hi <= lo:
        return {k_key(k): None for k in slopes}
    width = (hi - lo) / (DAMAGE_CLASSES - 1)
    settings = CountSettings(class_count=DAMAGE_CLASSES, class_width=width, class_offset=lo - width / 2)
    dr = channel_damage(r, settings, slopes)
    dy = channel_damage(y, settings, slopes)
    return {
        key: (dy.pseudo_damage[key] / dr.pseudo_damage[key] if dr.pseudo_damage[key] > 0 else None)
        for key in dr.pseudo_damage
    }


@dataclass(frozen=True)
class ChannelScores:
    """One response channel's agreement with its target (see the module docstring)."""

    name: str
    rms_error: float  # in band_hz when scored in a band, else full band
    rms_ratio: float
    peak_error: float  # (max|y| - max|r|) / max|r|
    trac: float
    sprague_geers: SpragueGeers
    psd_ratios: list[float | None] = field(default_factory=list)
    bands_hz: tuple[tuple[float, float], ...] = ()
    damage_ratio: dict[str, float | None] = field(default_factory=dict)
    band_hz: tuple[float, float] | None = None  # where rms_error, rms_ratio, TRAC and S-G were scored
    rms_error_full_band: float | None = None

    def to_dict(self) -> dict[str, Any]:
        sg = self.sprague_geers
        return {
            "name": self.name,
            "rms_error": self.rms_error,
            "rms_error_full_band": self.rms_error
            if self.rms_error_full_band is None
            else self.rms_error_full_band,
            "scored_band_hz": None if self.band_hz is None else list(self.band_hz),
            "rms_ratio": self.rms_ratio,
            "peak_error": self.peak_error,
            "trac": self.trac,
            "sprague_geers": {"M": sg.magnitude, "P": sg.phase, "C": sg.comprehensive},
            "psd_ratio": [
                {"band_hz": [lo, hi], "ratio": ratio}
                for (lo, hi), ratio in zip(self.bands_hz, self.psd_ratios, strict=True)
            ],
            "damage_ratio": dict(self.damage_ratio),
        }


def score_channel(
    name: str,
    target: ArrayLike,
    response: ArrayLike,
    rate_hz: float,
    *,
    bands_hz: Sequence[tuple[float, float]] = DEFAULT_BANDS_HZ,
    slopes: Sequence[float] = DEFAULT_DAMAGE_SLOPES,
    band_hz: tuple[float, float] | None = None,
) -> ChannelScores:
    """Every score of one channel; with `band_hz`, the RMS error and ratio, TRAC and Sprague-Geers in that band
    (peak, PSD ratios and damage always on the whole signals)."""
    r, y = _pair(target, response)
    peak_r = float(np.max(np.abs(r)))
    rb, yb = (
        (r, y) if band_hz is None else (band_passed(r, rate_hz, band_hz), band_passed(y, rate_hz, band_hz))
    )
    return ChannelScores(
        name=name,
        rms_error=relative_rms_error(rb, yb),
        rms_ratio=rms_ratio(rb, yb),
        peak_error=(float(np.max(np.abs(y))) - peak_r) / peak_r if peak_r > 0 else math.inf,
        trac=trac(rb, yb),
        sprague_geers=sprague_geers(rb, yb)
        if np.any(yb) and np.any(rb)
        else SpragueGeers(-1.0, 0.5, math.hypot(1.0, 0.5)),
        band_hz=None if band_hz is None else (float(band_hz[0]), float(band_hz[1])),
        rms_error_full_band=None if band_hz is None else relative_rms_error(r, y),
        psd_ratios=psd_band_ratios(r, y, rate_hz, bands_hz),
        bands_hz=tuple((float(lo), float(hi)) for lo, hi in bands_hz),
        damage_ratio=(damage_ratios(r, y, slopes) if np.any(y) else {k_key(k): 0.0 for k in slopes})
        if slopes
        else {},
    )
