"""On-line identification of f1, f2, f3 from the filtered pressure equation.

Why: the tracking-error law of Eq. 16 only learns the combination of f1 and f3 that tracking
needs (at the rig's low frequencies the valve flow f3 sqrt(.) u and the piston's displacement
flow f1 v nearly cancel, so their ratio is all z2 sees). The individual values live in the
small remainder, the compressibility flow dP_L/dt, and they are recovered only if every signal
in the regression has the same, correctly modelled dynamics. The valve's spool lag (80 Hz,
10 deg at 10 Hz) and the transducer's lag are far larger than that remainder, so both are put
into the regressors from their NOMINAL (datasheet) models:

    s P_L = f1 s x + f2 P_L + f3 q,    q = sqrt(P_s - sign(x_v) P_L) x_v,
    x_v = spool model (ZOH, 2nd order) of the command delayed by the nominal I/O delay

and, with the measured P_m = G(s) P_L (transducer lag G = 1 / (tau s + 1)) and a low-pass
H(s) = lam^2 / (s + lam)^2 that makes every term proper (no differentiated noise),

    y = s H P_m = f1 (s H G x_m) + f2 (H P_m) + f3 (H G q)  =  phi . f.

A recursive least-squares estimator with exponential forgetting and a bounded covariance trace
runs on the normalised form theta_i = f_i / f_i,nom (state[CS_THETA:+3], the estimates a run
records), projected onto the law's bounds. The backstepping law either uses these estimates
times corrections that Eq. 16 adapts, or only its own Eq. 16 values, the identifier monitoring
beside it (`backstepping.law_theta`). Offline, the batch solution of this regression recovers
f1, f2, f3 of the simulated rig to < 0.5 % (docs/simulation.md, hydraulic_id.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy import signal

from rig_worker.controllers.layout import (
    BS_F1N,
    BS_F2N,
    BS_F3N,
    BS_HI,
    BS_LO,
    BS_PS,
    CS_THETA,
    ID_DELAY,
    ID_F_DPL,
    ID_F_DX,
    ID_F_PL,
    ID_F_Q,
    ID_F_SPOOL,
    ID_FILT_SIZE,
    ID_FORGET,
    ID_MIN_PHI1,
    ID_ON,
    ID_P0,
    ID_PMAX,
    ID_SCALE,
    ID_WARMUP,
    IDS_ERR,
    IDS_P,
    IDS_SPOOL,
    IDS_TICKS,
    IDS_UHIST,
    IDS_Z,
)

MAX_ORDER = 3
MAX_DELAY = 8  # the command history kept in the state (IDS_UHIST has 9 entries)
REGRESSION_DISCRETISATION = "bilinear"  # the four regression filters (scipy.signal.cont2discrete method)
SPOOL_DISCRETISATION = "zoh"  # the spool model: the valve holds each command over a tick

TransferFunction = tuple[list[float], list[float]]  # continuous (num, den), descending powers of s


@dataclass(frozen=True)
class RegressionFilters:
    """Continuous transfer functions of the regression y = f1 phi1 + f2 phi2 + f3 phi3 and its spool model.

    The one definition shared by the on-line identifier (`pack_identifier`) and the batch one
    (`hydraulic_id.identify_hydraulics`). H = lam^2 / (s + lam)^2, G = 1 / (tau s + 1).
    """

    pressure_rate: TransferFunction  # y    = s H P_m
    position_rate: TransferFunction  # phi1 = s H G x_m
    pressure: TransferFunction  # phi2 = H P_m
    flow: TransferFunction  # phi3 = H G q
    spool: TransferFunction  # x_v / (u / 10 V) = w^2 / (s^2 + 2 zeta w s + w^2)


def regression_filters(
    *, bandwidth_hz: float, valve_freq_hz: float, valve_zeta: float, pressure_tau_s: float
) -> RegressionFilters:
    """The regression's filters for bandwidth_hz [Hz] of H, the spool model and the transducer lag tau [s]."""
    lam = 2.0 * np.pi * bandwidth_hz
    h_den = np.polymul([1.0, lam], [1.0, lam])
    g_den = [pressure_tau_s, 1.0] if pressure_tau_s > 0 else [1.0]
    hg_den = [float(c) for c in np.polymul(h_den, g_den)]
    h_den_list = [float(c) for c in h_den]
    w = 2.0 * np.pi * valve_freq_hz
    return RegressionFilters(
        pressure_rate=([lam * lam, 0.0], h_den_list),
        position_rate=([lam * lam, 0.0], hg_den),
        pressure=([lam * lam], h_den_list),
        flow=([lam * lam], hg_den),
        spool=([w * w], [1.0, 2.0 * valve_zeta * w, w * w]),
    )


def _padded(b: NDArray[np.float64], a: NDArray[np.float64]) -> NDArray[np.float64]:
    """(7,) b0..b3, a1..a3 of a discrete filter of order <= 3, normalised to a0 = 1."""
    b = np.ravel(np.asarray(b, float))
    a = np.ravel(np.asarray(a, float))
    b, a = b / a[0], a / a[0]
    order = len(a) - 1
    if order > MAX_ORDER or len(b) > order + 1:
        raise ValueError("identifier filters must be proper and of order <= 3")
    out = np.zeros(ID_FILT_SIZE)
    out[order + 1 - len(b) : order + 1] = b  # right-align: a shorter numerator means leading zeros
    out[4 : 4 + order] = a[1:]
    return out


def pack_identifier(
    p: NDArray[np.float64],
    *,
    dt_s: float,
    bandwidth_hz: float,
    memory_s: float,
    warmup_s: float,
    min_velocity_m_s: float,
    valve_freq_hz: float,
    valve_zeta: float,
    io_delay_ticks: int,
    pressure_tau_s: float,
    initial_covariance: float = 1e3,
    max_covariance_trace: float = 1e4,
) -> None:
    """Fill one actuator's identifier parameters (ID_* of `layout`) in p, from nominal data."""
    if not 0 <= io_delay_ticks <= MAX_DELAY:
        raise ValueError(f"identifier I/O delay must be in 0..{MAX_DELAY} ticks")
    if not (bandwidth_hz > 0 and memory_s > 0 and warmup_s >= 0):
        raise ValueError("identifier bandwidth and memory must be positive, warm-up >= 0")
    filters = regression_filters(
        bandwidth_hz=bandwidth_hz,
        valve_freq_hz=valve_freq_hz,
        valve_zeta=valve_zeta,
        pressure_tau_s=pressure_tau_s,
    )

    def discrete(tf: TransferFunction) -> NDArray[np.float64]:
        b, a, _ = signal.cont2discrete(tf, dt_s, method=REGRESSION_DISCRETISATION)
        return _padded(b, a)

    bs, as_, _ = signal.cont2discrete(filters.spool, dt_s, method=SPOOL_DISCRETISATION)
    p[ID_ON] = 1.0
    p[ID_F_DPL : ID_F_DPL + ID_FILT_SIZE] = discrete(filters.pressure_rate)
    p[ID_F_PL : ID_F_PL + ID_FILT_SIZE] = discrete(filters.pressure)
    p[ID_F_DX : ID_F_DX + ID_FILT_SIZE] = discrete(filters.position_rate)
    p[ID_F_Q : ID_F_Q + ID_FILT_SIZE] = discrete(filters.flow)
    # ZOH of a strictly proper model: b0 = 0, so the opening at tick k depends on the commands up to
    # k - 1 only. Stored advanced by one sample (b1, b2 in front), the filter is fed the command that
    # the valve saw during the last tick and returns the opening now.
    bs, as_ = np.ravel(bs) / as_[0], as_ / as_[0]
    spool = np.zeros(ID_FILT_SIZE)
    spool[0:2], spool[4:6] = bs[1:3], as_[1:3]
    p[ID_F_SPOOL : ID_F_SPOOL + ID_FILT_SIZE] = spool
    p[ID_DELAY] = float(io_delay_ticks)
    p[ID_FORGET] = float(np.exp(-dt_s / memory_s))
    p[ID_P0] = initial_covariance
    p[ID_PMAX] = max_covariance_trace
    p[ID_WARMUP] = float(round(warmup_s / dt_s))
    # y ~ f1 v: scale by the flow term of 0.1 m/s so the normalised regression is O(1)
    p[ID_SCALE] = abs(p[BS_F1N]) * 0.1
    p[ID_MIN_PHI1] = min_velocity_m_s / 0.1


@njit(cache=True, inline="always")
def _df2t(p: np.ndarray, c: int, s: np.ndarray, z: int, x: float) -> float:
    """One sample through the order-3 DF2T filter with coefficients p[c:c+7] and state s[z:z+3]."""
    y = p[c] * x + s[z]
    s[z] = p[c + 1] * x - p[c + 4] * y + s[z + 1]
    s[z + 1] = p[c + 2] * x - p[c + 5] * y + s[z + 2]
    s[z + 2] = p[c + 3] * x - p[c + 6] * y
    return y


@njit(cache=True)
def identifier_step(p: np.ndarray, s: np.ndarray, x_m: float, pl_m: float, u_prev: float) -> None:
    """One tick: update the regression filters and add the RLS correction to theta (s[CS_THETA:+3]).

    x_m [m], pl_m [Pa] are this tick's measurements, u_prev [V] the command sent last tick.
    """
    # command history: IDS_UHIST + d = the command sent d + 1 ticks ago
    for d in range(MAX_DELAY, 0, -1):
        s[IDS_UHIST + d] = s[IDS_UHIST + d - 1]
    s[IDS_UHIST] = u_prev
    delay = int(p[ID_DELAY])
    # over the last tick the valve integrated the command sent delay + 1 ticks ago
    spool = _df2t(p, ID_F_SPOOL, s, IDS_Z + 12, s[IDS_UHIST + delay])
    s[IDS_SPOOL] = spool
    ps = p[BS_PS]
    sq = np.sqrt(max(ps - pl_m, 0.01 * ps)) if spool >= 0.0 else np.sqrt(max(ps + pl_m, 0.01 * ps))
    scale = p[ID_SCALE]
    y = _df2t(p, ID_F_DPL, s, IDS_Z, pl_m) / scale
    phi1 = _df2t(p, ID_F_DX, s, IDS_Z + 6, x_m) * p[BS_F1N] / scale
    phi2 = _df2t(p, ID_F_PL, s, IDS_Z + 3, pl_m) * p[BS_F2N] / scale
    phi3 = _df2t(p, ID_F_Q, s, IDS_Z + 9, sq * spool) * p[BS_F3N] / scale
    s[IDS_TICKS] += 1.0
    if s[IDS_TICKS] == 1.0:
        for j in range(9):
            s[IDS_P + j] = p[ID_P0] if j % 4 == 0 else 0.0
    if s[IDS_TICKS] <= p[ID_WARMUP] or abs(phi1) < p[ID_MIN_PHI1]:
        return  # filter transients; near the valve's null its flow is leakage, not the orifice law
    phi = (phi1, phi2, phi3)
    err = y
    for j in range(3):
        err -= phi[j] * s[CS_THETA + j]
    s[IDS_ERR] = err
    # RLS with forgetting mu: K = P phi / (mu + phi' P phi), P = (P - K phi' P) / mu
    pp = IDS_P
    pphi = (
        s[pp] * phi1 + s[pp + 1] * phi2 + s[pp + 2] * phi3,
        s[pp + 3] * phi1 + s[pp + 4] * phi2 + s[pp + 5] * phi3,
        s[pp + 6] * phi1 + s[pp + 7] * phi2 + s[pp + 8] * phi3,
    )
    den = phi1 * pphi[0] + phi2 * pphi[1] + phi3 * pphi[2]
    mu = p[ID_FORGET]
    trace = 0.0
    for r in range(3):
        trace += s[IDS_P + 4 * r]
    if trace > p[ID_PMAX]:
        mu = 1.0  # no forgetting while the covariance is at its bound (no wind-up when idle)
    den += mu
    # P stays exactly symmetric (it starts diagonal, and pphi_r pphi_c = pphi_c pphi_r in floating
    # point): the upper triangle is computed, the lower one mirrors it (the same bits, 6 of 9 divisions)
    for r in range(3):
        for c in range(r, 3):
            v = (s[IDS_P + 3 * r + c] - pphi[r] * pphi[c] / den) / mu
            s[IDS_P + 3 * r + c] = v
            s[IDS_P + 3 * c + r] = v
    for j in range(3):
        th = s[CS_THETA + j] + pphi[j] / den * err
        s[CS_THETA + j] = min(max(th, p[BS_LO + j]), p[BS_HI + j])
