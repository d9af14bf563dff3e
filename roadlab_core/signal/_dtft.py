"""Private numba kernel: DTFT moments of a uniformly sampled signal at one frequency, for frequency refinement."""

from __future__ import annotations

import numba
import numpy as np

_RESEED = 512  # samples between exact re-evaluations of the rotating phasor (bounds rounding drift)


@numba.njit(cache=True, nogil=True)
def _dtft_moments(r: np.ndarray, w: float, dt: float) -> np.ndarray:
    """Moments at t_n = n dt, as a (12,) float array of real/imaginary pairs:

    X_p = sum_n t_n^p r_n exp(-i w t_n)   (p = 0, 1, 2)    -> out[0:6]
    Z_p = sum_n t_n^p exp(-2 i w t_n)     (p = 0, 1, 2)    -> out[6:12]

    r : (N,) float64; w : rad/s; dt : s. O(N) with no transcendental call per sample: the
    phasor advances by one complex multiplication and is re-seeded exactly every _RESEED samples.
    """
    n = r.size
    step_c = np.cos(w * dt)
    step_s = -np.sin(w * dt)
    out = np.zeros(12)
    c = 1.0
    s = 0.0
    for i in range(n):
        if i % _RESEED == 0:
            c = np.cos(w * dt * i)
            s = -np.sin(w * dt * i)
        t = i * dt
        t2 = t * t
        v = r[i]
        a = v * c
        b = v * s
        out[0] += a
        out[1] += b
        out[2] += t * a
        out[3] += t * b
        out[4] += t2 * a
        out[5] += t2 * b
        c2 = c * c - s * s  # exp(-2 i w t)
        s2 = 2.0 * c * s
        out[6] += c2
        out[7] += s2
        out[8] += t * c2
        out[9] += t * s2
        out[10] += t2 * c2
        out[11] += t2 * s2
        c, s = c * step_c - s * step_s, c * step_s + s * step_c
    return out


@numba.njit(cache=True, nogil=True)
def _mat2_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty((2, 2))
    for i in range(2):
        for j in range(2):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j]
    return out


@numba.njit(cache=True, nogil=True)
def _quad(x: np.ndarray, m: np.ndarray, y: np.ndarray) -> float:
    return x[0] * (m[0, 0] * y[0] + m[0, 1] * y[1]) + x[1] * (m[1, 0] * y[0] + m[1, 1] * y[1])


@numba.njit(cache=True, nogil=True)
def _projection_energy(r: np.ndarray, w: float, dt: float) -> tuple[float, float, float]:
    """(E, dE/dw, d2E/dw2): least-squares projection energy of r (N,) onto span{cos w t, sin w t}.

    E(w) = v^T M^-1 v, v = (sum r cos, sum r sin), M = the pair's 2x2 Gram matrix; the
    derivatives follow from d(M^-1) = -M^-1 dM M^-1 with v, M and their derivatives taken
    from the DTFT moments of _dtft_moments.
    """
    n = r.size
    m = _dtft_moments(r, w, dt)
    v = np.array([m[0], -m[1]])
    dv = np.array([m[3], m[2]])
    d2v = np.array([-m[4], m[5]])
    gram = 0.5 * np.array([[n + m[6], -m[7]], [-m[7], n - m[6]]])
    dgram = np.array([[m[9], m[8]], [m[8], -m[9]]])
    d2gram = 2.0 * np.array([[-m[10], m[11]], [m[11], m[10]]])
    det = gram[0, 0] * gram[1, 1] - gram[0, 1] * gram[1, 0]
    p = np.array([[gram[1, 1], -gram[0, 1]], [-gram[1, 0], gram[0, 0]]]) / det
    p_dg = _mat2_mul(p, dgram)
    dp = -_mat2_mul(p_dg, p)
    d2p = -_mat2_mul(_mat2_mul(p, d2gram), p) + 2.0 * _mat2_mul(_mat2_mul(p_dg, p_dg), p)
    energy = _quad(v, p, v)
    grad = 2.0 * _quad(dv, p, v) + _quad(v, dp, v)
    curv = 2.0 * _quad(d2v, p, v) + 2.0 * _quad(dv, p, dv) + 4.0 * _quad(dv, dp, v) + _quad(v, d2p, v)
    return energy, grad, curv


@numba.njit(cache=True, nogil=True)
def _cos_sin_into(w: float, dt: float, cos_out: np.ndarray, sin_out: np.ndarray) -> None:
    """cos_out[n] = cos(w n dt), sin_out[n] = sin(w n dt) by the same re-seeded phasor recurrence."""
    step_c = np.cos(w * dt)
    step_s = np.sin(w * dt)
    c = 1.0
    s = 0.0
    for i in range(cos_out.size):
        if i % _RESEED == 0:
            c = np.cos(w * dt * i)
            s = np.sin(w * dt * i)
        cos_out[i] = c
        sin_out[i] = s
        c, s = c * step_c - s * step_s, c * step_s + s * step_c
