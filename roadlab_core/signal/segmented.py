"""Segmented harmonic model for long records: overlapping windowed fits blended by a smooth partition of unity.

A fixed number of frequencies cannot represent minutes of broadband road (a record of
bandwidth B and length T has about 2 B T degrees of freedom, ../shared/paper/NOTES.md "Fit length"). The
segmented model fits each of J overlapping windows [s_j, e_j] with its own harmonic series
(a_j, x_j) and blends them with weights w_j(t) that sum to one everywhere:

    a(t) = sum_j w_j(t) a_j(t)            x(t) = sum_j w_j(t) x_j(t)

Each weight rises over the overlap with the previous window and falls over the overlap with
the next one through the septic smoothstep S(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7 (u in [0, 1]),
whose first three derivatives vanish at both ends, so the w_j are C^3 and the blended
acceleration and displacement are continuous with their first three derivatives (what the
controller needs). Derivatives are exact, by the product (Leibniz) rule with the analytic
window derivatives: d^n(w a)/dt^n = sum_m C(n, m) w^(m) a^(n-m).

The blended displacement is sum w_j x_j, so its second derivative is

    x'' = sum_j w_j a_j + 2 w_j' x_j' + w_j'' x_j

i.e. the blended acceleration plus window cross terms that live only inside the overlaps and
scale with 1/overlap and 1/overlap^2 times the segments' velocity and displacement (small
for road content above 0.5 Hz; tests quantify them on real data). ``acceleration()`` returns
the blended acceleration, ``displacement(t, 2)`` the exact second derivative of the blended
displacement.

Outside the first/last window the first/last segment's series continues (weights 1).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from roadlab_core.errors import InvalidInput
from roadlab_core.signal.harmonic import HarmonicSeries
from roadlab_core.signal.harmonic_fit import (
    DEFAULT_K,
    HarmonicFit,
    fit_harmonics,
    fit_to_target_r2,
    metrics,
    single_threaded_blas,
)
from roadlab_core.signal.smoothstep import smoothstep

DEFAULT_WINDOW_S = 10.0  # s, length of each segment
DEFAULT_OVERLAP_S = 2.0  # s, length of each blend between neighbouring segments
MAX_ORDER = 3  # highest derivative the model serves
MAX_SEGMENTS = 10_000  # windows per fit; a tiny window_s on a long record is refused, not allocated
MIN_SEGMENT_SAMPLES = 8  # samples a window must hold to be fitted


@dataclass(frozen=True)
class SegmentedHarmonicModel:
    """A partition-of-unity blend of harmonic series (see the module docstring).

    segments : J harmonic series (each with its own t0_s)
    starts_s, ends_s : (J,) float, s, window bounds; consecutive windows overlap by ``overlap_s``
    overlap_s : s, blend length (0 < overlap_s <= the shortest hop between window starts)
    """

    segments: tuple[HarmonicSeries, ...]
    starts_s: NDArray[np.float64]
    ends_s: NDArray[np.float64]
    overlap_s: float

    def __post_init__(self) -> None:
        starts = np.asarray(self.starts_s, dtype=float)
        ends = np.asarray(self.ends_s, dtype=float)
        j = len(self.segments)
        if j == 0 or starts.shape != (j,) or ends.shape != (j,):
            raise ValueError("need one (start, end) per segment and at least one segment")
        if not np.all(ends > starts):
            raise ValueError("each window must end after it starts")
        if j > 1:
            overlaps = ends[:-1] - starts[1:]
            if not np.allclose(overlaps, self.overlap_s, rtol=1e-9, atol=1e-9):
                raise ValueError("consecutive windows must overlap by exactly overlap_s")
            if np.any(np.diff(starts) < self.overlap_s - 1e-9) or self.overlap_s <= 0:
                raise ValueError("overlap must be positive and no longer than the hop between windows")
        object.__setattr__(self, "segments", tuple(self.segments))
        object.__setattr__(self, "starts_s", starts)
        object.__setattr__(self, "ends_s", ends)
        object.__setattr__(self, "overlap_s", float(self.overlap_s))

    @property
    def n_segments(self) -> int:
        return len(self.segments)

    @property
    def span_s(self) -> tuple[float, float]:
        return float(self.starts_s[0]), float(self.ends_s[-1])

    def weight(self, j: int, t: ArrayLike, order: int = 0) -> NDArray[np.float64]:
        """d^order w_j / dt^order at times t (s); sum_j w_j = 1, sum_j w_j^(m) = 0 for m >= 1."""
        tt = np.asarray(t, dtype=float)
        rise = self._rise_derivs(j, tt, order)
        fall = self._fall_derivs(j, tt, order)
        out = np.zeros_like(tt)
        for m in range(order + 1):
            out += math.comb(order, m) * rise[m] * fall[order - m]
        return out

    def acceleration(self, t: ArrayLike, order: int = 0) -> NDArray[np.float64]:
        """d^order a / dt^order of the blended acceleration sum_j w_j a_j at times t (s)."""
        return self._blend(t, order, "acceleration")

    def displacement(self, t: ArrayLike, order: int = 0) -> NDArray[np.float64]:
        """d^order x / dt^order of the blended displacement sum_j w_j x_j (m, m/s, m/s^2, m/s^3)."""
        return self._blend(t, order, "displacement")

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form; ``from_dict(to_dict())`` rebuilds an identical model (floats round-trip exactly)."""
        return {
            "kind": "segmented",
            "overlap_s": self.overlap_s,
            "starts_s": self.starts_s.tolist(),
            "ends_s": self.ends_s.tolist(),
            "segments": [s.to_dict() for s in self.segments],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SegmentedHarmonicModel:
        try:
            return cls(
                segments=tuple(HarmonicSeries.from_dict(s) for s in data["segments"]),
                starts_s=np.asarray(data["starts_s"], dtype=float),
                ends_s=np.asarray(data["ends_s"], dtype=float),
                overlap_s=float(data["overlap_s"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise InvalidInput(f"not a valid segmented harmonic model: {exc}") from exc

    # -- internals

    def _blend(self, t: ArrayLike, order: int, kind: str) -> NDArray[np.float64]:
        if not 0 <= order <= MAX_ORDER:
            raise ValueError(f"order must be 0..{MAX_ORDER}")
        tt = np.asarray(t, dtype=float)
        flat = tt.ravel()
        out = np.zeros_like(flat)
        last = self.n_segments - 1
        for j, series in enumerate(self.segments):
            lo = -np.inf if j == 0 else self.starts_s[j]
            hi = np.inf if j == last else self.ends_s[j]
            sel = np.flatnonzero((flat >= lo) & (flat <= hi))
            if sel.size == 0:
                continue
            ts = flat[sel]
            evaluate = series.acceleration if kind == "acceleration" else series.displacement
            total = np.zeros(sel.size)
            for m in range(order + 1):
                w_m = self.weight(j, ts, m)
                if np.any(w_m):
                    total += math.comb(order, m) * w_m * evaluate(ts, order - m)
            out[sel] += total
        return out.reshape(tt.shape)

    def _rise_derivs(self, j: int, t: NDArray[np.float64], order: int) -> list[NDArray[np.float64]]:
        if j == 0:
            return [np.ones_like(t)] + [np.zeros_like(t)] * order
        u = (t - self.starts_s[j]) / self.overlap_s
        return [smoothstep(u, m) / self.overlap_s**m for m in range(order + 1)]

    def _fall_derivs(self, j: int, t: NDArray[np.float64], order: int) -> list[NDArray[np.float64]]:
        if j == self.n_segments - 1:
            return [np.ones_like(t)] + [np.zeros_like(t)] * order
        u = (t - (self.ends_s[j] - self.overlap_s)) / self.overlap_s
        return [1.0 - smoothstep(u, 0)] + [-smoothstep(u, m) / self.overlap_s**m for m in range(1, order + 1)]


@dataclass(frozen=True)
class SegmentedFit:
    """A segmented fit of a whole record and its quality on all samples.

    model : the blended model; fits : the per-window HarmonicFit (their own R^2 etc.)
    r2, rmse, mae : Eq. 4, 2, 3 of the blended acceleration on the whole record (channel unit)
    seconds : wall time, s
    """

    model: SegmentedHarmonicModel
    fits: tuple[HarmonicFit, ...]
    r2: float
    rmse: float
    mae: float
    seconds: float
    method: str
    window_s: float
    overlap_s: float
    n_samples: int
    sample_rate_hz: float

    @property
    def k_total(self) -> int:
        return sum(f.k for f in self.fits)

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "segmented": True,
            "r2": self.r2,
            "rmse": self.rmse,
            "mae": self.mae,
            "seconds": self.seconds,
            "window_s": self.window_s,
            "overlap_s": self.overlap_s,
            "n_segments": self.model.n_segments,
            "k_total": self.k_total,
            "n_samples": self.n_samples,
            "sample_rate_hz": self.sample_rate_hz,
            "segment_r2": [f.r2 for f in self.fits],
            "model": self.model.to_dict(),
        }


def segment_bounds(
    t_start_s: float, t_end_s: float, window_s: float, overlap_s: float
) -> NDArray[np.float64]:
    """(J, 2) window bounds covering [t_start_s, t_end_s] with equal windows of about window_s (s).

    The number of windows is the smallest that keeps each window no longer than window_s; the
    windows are then stretched equally so the last one ends exactly at t_end_s. Consecutive
    windows overlap by exactly overlap_s; overlap_s must be at most half a window.
    """
    span = t_end_s - t_start_s
    if not (window_s > 0 and overlap_s > 0):
        raise InvalidInput(f"segment window ({window_s:g} s) and overlap ({overlap_s:g} s) must be positive")
    if overlap_s > window_s / 2:
        raise InvalidInput(
            f"overlap ({overlap_s:g} s) must be at most half the segment window ({window_s:g} s)"
        )
    if span <= window_s:
        return np.array([[t_start_s, t_end_s]])
    count = math.ceil((span - overlap_s) / (window_s - overlap_s) - 1e-9)
    if count > MAX_SEGMENTS:
        raise InvalidInput(
            f"segment window ({window_s:g} s) splits {span:g} s into {count} windows;"
            f" at most {MAX_SEGMENTS} are allowed (use a longer window)"
        )
    hop = (span - overlap_s) / count
    starts = t_start_s + hop * np.arange(count)
    ends = starts + hop + overlap_s
    ends[-1] = t_end_s
    return np.column_stack([starts, ends])


@single_threaded_blas
def fit_segmented(
    t: ArrayLike,
    y: ArrayLike,
    *,
    k: int = DEFAULT_K,
    window_s: float = DEFAULT_WINDOW_S,
    overlap_s: float = DEFAULT_OVERLAP_S,
    method: str = "estimated",
    band_hz: tuple[float, float] | None = None,
    target_r2: float | None = None,
    **options: Any,
) -> SegmentedFit:
    """Fit every overlapping window of (t, y) with its own harmonic series and blend them.

    t : (N,) float, s, uniform; y : (N,) float, channel unit.
    k : frequencies per window (the maximum per window when target_r2 is given).
    window_s, overlap_s : segment length and blend length, s (overlap <= window / 2).
    method : "estimated" or "fft-bins"; band_hz : frequency band (Hz) of every window's fit.
    target_r2 : if given, each window uses the smallest K (<= k) reaching this R^2 (estimated method).
    """
    started = time.perf_counter()
    tt = np.asarray(t, dtype=float)
    yy = np.asarray(y, dtype=float)
    if tt.ndim != 1 or tt.shape != yy.shape or tt.size < 2:
        raise InvalidInput("t and y must be 1-D arrays of equal length (at least 2 samples)")
    fs = 1.0 / float(np.median(np.diff(tt)))
    if window_s * fs < MIN_SEGMENT_SAMPLES and tt.size > MIN_SEGMENT_SAMPLES:
        raise InvalidInput(
            f"segment window ({window_s:g} s) holds fewer than {MIN_SEGMENT_SAMPLES} samples"
            f" at {fs:g} Hz (use a window of at least {MIN_SEGMENT_SAMPLES / fs:g} s)"
        )
    bounds = segment_bounds(float(tt[0]), float(tt[-1]) + 1.0 / fs, window_s, overlap_s)
    fits: list[HarmonicFit] = []
    for start, end in bounds:
        sel = (tt >= start - 0.5 / fs) & (tt < end - 0.5 / fs)
        ts, ys = tt[sel], yy[sel]
        if target_r2 is not None:
            if method != "estimated":
                raise InvalidInput("a target R^2 needs the estimated-frequency method")
            fits.append(fit_to_target_r2(ts, ys, target_r2, k, band_hz=band_hz, **options))
        else:
            fits.append(fit_harmonics(ts, ys, k, method=method, band_hz=band_hz, **options))
    overlap = overlap_s if len(bounds) > 1 else min(overlap_s, float(bounds[0, 1] - bounds[0, 0]))
    model = SegmentedHarmonicModel(
        segments=tuple(f.series for f in fits),
        starts_s=bounds[:, 0],
        ends_s=bounds[:, 1],
        overlap_s=overlap,
    )
    r2, rmse, mae = metrics(yy, model.acceleration(tt))
    return SegmentedFit(
        model=model,
        fits=tuple(fits),
        r2=r2,
        rmse=rmse,
        mae=mae,
        seconds=time.perf_counter() - started,
        method=method,
        window_s=float(window_s),
        overlap_s=float(overlap_s),
        n_samples=int(yy.size),
        sample_rate_hz=fs,
    )


def fit_model(
    t: ArrayLike,
    y: ArrayLike,
    *,
    k: int = DEFAULT_K,
    method: str = "estimated",
    band_hz: tuple[float, float] | None = None,
    segmented: bool = False,
    window_s: float = DEFAULT_WINDOW_S,
    overlap_s: float = DEFAULT_OVERLAP_S,
    target_r2: float | None = None,
) -> HarmonicFit | SegmentedFit:
    """The one entry point for a fit as the API and CLI describe it: segmented or one series,
    a fixed K or the smallest K (<= k) reaching target_r2. Shapes and units as in fit_segmented."""
    if segmented:
        return fit_segmented(
            t,
            y,
            k=k,
            window_s=window_s,
            overlap_s=overlap_s,
            method=method,
            band_hz=band_hz,
            target_r2=target_r2,
        )
    if target_r2 is not None:
        return fit_to_target_r2(t, y, target_r2, k, band_hz=band_hz)
    return fit_harmonics(t, y, k, method=method, band_hz=band_hz)


def model_from_dict(data: Mapping[str, Any]) -> HarmonicSeries | SegmentedHarmonicModel:
    """Rebuild either model kind from its ``to_dict()`` form (dispatch on ``kind``)."""
    kind = data.get("kind", "harmonic") if isinstance(data, Mapping) else None
    if kind == "segmented":
        return SegmentedHarmonicModel.from_dict(data)
    if kind == "harmonic":
        try:
            return HarmonicSeries.from_dict(data)
        except ValueError as exc:
            raise InvalidInput(str(exc)) from exc
    raise InvalidInput(f"unknown model kind {kind!r}; expected 'harmonic' or 'segmented'")
