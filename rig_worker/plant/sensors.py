"""Compiled sensor and output models of the simulated rig: what the controller sees and what the valve gets.

Position: true x (as it was `position_latency_s` ago) + Gaussian noise, quantised to the encoder LSB. Pressure: first-order
transducer lag (tau), + Gaussian noise, quantised to the ADC LSB. Output: saturation to
+/-u_max and quantisation to the DAC LSB. Noise comes from a pre-drawn standard-normal
array so that chunked (resumable) runs are bit-identical to one long run.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rig_worker.plant.model import Y_PA, Y_X, _latent_position
from rig_worker.plant.params import P_PN, P_PQ, P_PTAU, P_UMAX, P_UQ, P_XN, P_XQ

N_NOISE = 6  # standard normals per tick: x0, x1, pA0, pB0, pA1, pB1


@njit(cache=True, inline="always")
def _quantise(value: float, lsb: float) -> float:
    if lsb > 0.0:
        return lsb * np.round(value / lsb)
    return value


@njit(cache=True)
def _pressure_alpha(p: np.ndarray, dt: float) -> float:
    """Per-tick gain of the transducer's first-order lag (1: no lag)."""
    tau = p[P_PTAU]
    return 1.0 if tau <= 0.0 else 1.0 - np.exp(-dt / tau)


@njit(cache=True, inline="always")
def _measure(
    y: np.ndarray,
    io: np.ndarray,
    latency_ticks: float,
    dt: float,
    p: np.ndarray,
    alpha: float,
    pfilt: np.ndarray,
    noise: np.ndarray,
    meas: np.ndarray,
) -> None:
    """Sample the sensors: meas (2, 3) = x [m], p_A [Pa], p_B [Pa]; pfilt (2, 2) transducer states.

    alpha = `_pressure_alpha(p, dt)`, computed once per run. The position is latency_ticks old
    (from the piston's history in io, `rig_worker.plant.model.IO_XHIST`) when latency_ticks > 0.
    """
    for i in range(2):
        o = 6 * i
        x = _latent_position(io, i, latency_ticks, dt) if latency_ticks > 0.0 else y[o + Y_X]
        meas[i, 0] = _quantise(x + p[P_XN] * noise[i], p[P_XQ])
        for j in range(2):
            pf = pfilt[i, j] + alpha * (y[o + Y_PA + j] - pfilt[i, j])
            pfilt[i, j] = pf
            meas[i, 1 + j] = _quantise(pf + p[P_PN] * noise[2 + 2 * i + j], p[P_PQ])


@njit(cache=True, inline="always")
def _output(u: float, p: np.ndarray) -> float:
    """DAC: saturate to +/-u_max, then quantise [V]."""
    umax = p[P_UMAX]
    u = min(max(u, -umax), umax)
    return _quantise(u, p[P_UQ])
