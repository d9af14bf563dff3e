"""Fast evaluation of displacement sources with their first three derivatives, at any times or on a grid.

A reference needs x, v, a and jerk of its sources at every tick. Asking a source for the
four orders one by one repeats the trigonometry four times (and a segmented model's Leibniz
blend up to ten times), which makes a 300 s, 30-segment reference take minutes. Here:

- `source_derivatives(source, t)`: all four orders from one cos/sin evaluation per harmonic
  (HarmonicSeries, SegmentedHarmonicModel), or the source's own `displacement(t, order)`.
- `grid_derivatives(source, offset_s, dt_s, k0, n)`: the same at t_k = offset_s + k dt_s,
  k = k0 .. k0 + n - 1, with a compiled rotation recurrence (cos/sin of w (t + dt) from those
  at t) re-anchored with exact cos/sin at every multiple of `_ANCHOR` in k, so a value depends
  only on k, never on where a chunk starts: chunked sampling is bit-for-bit identical to one
  request. Rounding drift within an anchor block stays below ~1e-13 relative.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from roadlab_core.errors import InvalidInput
from roadlab_core.signal.harmonic import HarmonicSeries
from roadlab_core.signal.segmented import SegmentedHarmonicModel

_ANCHOR = 256  # grid indices between exact cos/sin evaluations
_BINOMIAL = ((1,), (1, 1), (1, 2, 1), (1, 3, 3, 1))


def product_rule(f: NDArray[np.float64], g: NDArray[np.float64]) -> NDArray[np.float64]:
    """Derivatives 0..3 of f*g from those of f and g, each (4, ...): Leibniz' rule."""
    out = np.empty(np.broadcast_shapes(f.shape, g.shape))
    for n, coeffs in enumerate(_BINOMIAL):
        out[n] = sum(c * f[k] * g[n - k] for k, c in enumerate(coeffs))
    return out


def source_derivatives(source: object, times: ArrayLike) -> NDArray[np.float64]:
    """(4, N): displacement and its first three time derivatives of `source` at times (N,) [s]."""
    t = np.asarray(times, dtype=np.float64)
    if isinstance(source, HarmonicSeries):
        return _harmonic(series=source, t=t)
    if isinstance(source, SegmentedHarmonicModel):
        return _segmented(source, t, lambda s, idx: _harmonic(s, t[idx]))
    evaluate = source.displacement  # type: ignore[attr-defined]
    out = np.stack([np.asarray(evaluate(t, order), dtype=np.float64).reshape(t.shape) for order in range(4)])
    if not np.all(np.isfinite(out)):
        raise InvalidInput("the displacement source gives non-finite values in the reference window")
    return out


def grid_derivatives(source: object, offset_s: float, dt_s: float, k0: int, n: int) -> NDArray[np.float64]:
    """(4, n): as `source_derivatives` at t_k = offset_s + k dt_s for k = k0 .. k0 + n - 1."""
    if isinstance(source, HarmonicSeries):
        return _harmonic_grid(source, offset_s, dt_s, k0, n)
    k = np.arange(k0, k0 + n)
    t = np.asarray(offset_s + k * dt_s, dtype=np.float64)
    if isinstance(source, SegmentedHarmonicModel):
        return _segmented(
            source, t, lambda s, idx: _harmonic_grid(s, offset_s, dt_s, int(k[idx[0]]), idx.size)
        )
    return source_derivatives(source, t)


def _coefficients(
    series: HarmonicSeries,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(w, p, r): x = sum p cos(w t') + r sin(w t'), t' = t - t0 (the double integral of the acceleration)."""
    w = 2.0 * np.pi * series.frequencies_hz
    return w, -series.cos / w**2, -series.sin / w**2


def _harmonic(series: HarmonicSeries, t: NDArray[np.float64]) -> NDArray[np.float64]:
    if series.k == 0 or t.size == 0:
        return np.zeros((4, t.size))
    w, p, r = _coefficients(series)
    phase = np.outer(t - series.t0_s, w)
    c, s = np.cos(phase), np.sin(phase)
    out = np.empty((4, t.size))
    for n in range(4):  # each derivative maps (p, r) -> (r w, -p w)
        out[n] = c @ p + s @ r
        p, r = r * w, -p * w
    return out


def _harmonic_grid(
    series: HarmonicSeries, offset_s: float, dt_s: float, k0: int, n: int
) -> NDArray[np.float64]:
    out = np.zeros((4, n))
    if series.k == 0 or n == 0:
        return out
    if not (math.isfinite(offset_s) and math.isfinite(dt_s) and dt_s > 0):
        raise ValueError("grid needs a finite offset and a positive step")
    w, p, r = _coefficients(series)
    _harmonic_grid_kernel(w, p, r, float(offset_s - series.t0_s), float(dt_s), int(k0), out)
    return out


@njit(cache=True)
def _harmonic_grid_kernel(
    w: NDArray[np.float64],
    p: NDArray[np.float64],
    r: NDArray[np.float64],
    base: float,
    dt: float,
    k0: int,
    out: NDArray[np.float64],
) -> None:
    """out[:, i] += x, v, a, jerk at t_i = base + (k0 + i) dt for sum_j p_j cos(w_j t) + r_j sin(w_j t)."""
    n = out.shape[1]
    m = w.size
    cd = np.cos(w * dt)
    sd = np.sin(w * dt)
    c = np.empty(m)
    s = np.empty(m)
    for i in range(n):
        k = k0 + i
        if i == 0 or k % _ANCHOR == 0:
            anchor = (k // _ANCHOR) * _ANCHOR
            for j in range(m):
                phase = w[j] * (base + anchor * dt)
                c[j] = math.cos(phase)
                s[j] = math.sin(phase)
            for _ in range(k - anchor):  # walk from the anchor to k (only at a chunk's start)
                for j in range(m):
                    c[j], s[j] = c[j] * cd[j] - s[j] * sd[j], s[j] * cd[j] + c[j] * sd[j]
        x0 = 0.0
        x1 = 0.0
        x2 = 0.0
        x3 = 0.0
        for j in range(m):
            wj = w[j]
            x = p[j] * c[j] + r[j] * s[j]
            y = wj * (r[j] * c[j] - p[j] * s[j])
            x0 += x
            x1 += y
            x2 -= wj * wj * x
            x3 -= wj * wj * y
            c[j], s[j] = c[j] * cd[j] - s[j] * sd[j], s[j] * cd[j] + c[j] * sd[j]
        out[0, i] += x0
        out[1, i] += x1
        out[2, i] += x2
        out[3, i] += x3


def _segmented(
    model: SegmentedHarmonicModel, t: NDArray[np.float64], evaluate: object
) -> NDArray[np.float64]:
    """Leibniz blend sum_j w_j x_j with one 4-order evaluation of each segment (same segments and weights
    as `SegmentedHarmonicModel.displacement`)."""
    out = np.zeros((4, t.size))
    last = model.n_segments - 1
    for j, series in enumerate(model.segments):
        lo = -np.inf if j == 0 else model.starts_s[j]
        hi = np.inf if j == last else model.ends_s[j]
        idx = np.flatnonzero((t >= lo) & (t <= hi))
        if idx.size == 0:
            continue
        ts = t[idx]
        weights = np.stack([model.weight(j, ts, m) for m in range(4)])
        out[:, idx] += product_rule(weights, evaluate(series, idx))  # type: ignore[operator]
    return out
