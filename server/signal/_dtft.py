"""Private numba kernel: the DTFT of a uniformly sampled signal and its first two w-derivatives at one point."""

from __future__ import annotations

import numba
import numpy as np

_RESEED = 512  # samples between exact re-evaluations of the rotating phasor (bounds rounding drift)


@numba.njit(cache=True, nogil=True, fastmath=False)
def _dtft_moments(r: np.ndarray, w: float, dt: float) -> tuple[float, float, float, float, float, float]:
    """Real and imaginary parts of sum_n t_n^p r_n exp(-i w t_n), p = 0, 1, 2, with t_n = n dt.

    r : (N,) float64; w : rad/s; dt : s. Returns (X0re, X0im, X1re, X1im, X2re, X2im). O(N), no
    transcendental call per sample: the phasor is advanced by one complex multiplication and
    re-seeded exactly every _RESEED samples.
    """
    n = r.size
    step_c = np.cos(w * dt)
    step_s = -np.sin(w * dt)
    x0r = x0i = x1r = x1i = x2r = x2i = 0.0
    c = 1.0
    s = 0.0
    for i in range(n):
        if i % _RESEED == 0:
            c = np.cos(w * dt * i)
            s = -np.sin(w * dt * i)
        t = i * dt
        v = r[i]
        a = v * c
        b = v * s
        x0r += a
        x0i += b
        x1r += t * a
        x1i += t * b
        x2r += t * t * a
        x2i += t * t * b
        c, s = c * step_c - s * step_s, c * step_s + s * step_c
    return x0r, x0i, x1r, x1i, x2r, x2i
