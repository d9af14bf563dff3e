"""Compiled equations of motion of the simulated rig and its fixed-step integrator.

State vector y (Y_SIZE = 20), per actuator i in (0 front, 1 rear) at offset 6 i:
    x [m] (actuator coordinate, 0 = retracted), v [m/s], p_A [Pa], p_B [Pa],
    x_v [1] spool opening (-1..1 = -10..10 V), w_v [1/s] spool velocity
then the motorcycle (deviations from static equilibrium) at offset 12:
    z_s [m] sprung heave, th [rad] pitch (nose up), z_u0, z_u1 [m] unsprung, then their rates.

Per actuator (Eq. 5-7 generalised to chamber pressures with dead volumes):
    M x''   = A_A p_A - A_B p_B - F_friction(v) - M g - F_tyre - F_stop
    p_A'    = beta / V_A(x) (Q_A - A_A v - Q_int),  V_A = V_0 + A_A x
    p_B'    = beta / V_B(x) (-Q_B + A_B v + Q_int), V_B = V_0 + A_B (stroke - x)
    x_v''   = w^2 (u / u_max - x_v) - 2 zeta w x_v'   (|x_v'| rate-limited)
with the four-land critically lapped valve Q = K_v x_v sqrt(dp) (regularised linear below
a small drop), laminar null leakage of the lands, cross-piston leakage Q_int = C (p_A - p_B).
Tyres push only (lift-off allowed); the bike is a pitch-plane 4-DOF model.

Integration: classical RK4 with `n_sub` sub-steps per loop tick, the valve command held
(zero-order hold) over the tick; pressures are kept >= 0 (cavitation floor) after each sub-step.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rig_worker.plant.params import (
    P_AA,
    P_AB,
    P_BETA,
    P_BIKE,
    P_BV,
    P_CIL,
    P_CNULL,
    P_CS0,
    P_CS1,
    P_CSTOP,
    P_CT,
    P_DPLIN,
    P_FC,
    P_FS,
    P_G,
    P_IS,
    P_KS0,
    P_KS1,
    P_KSTOP,
    P_KT0,
    P_KT1,
    P_KV,
    P_LF,
    P_LR,
    P_MP,
    P_MS,
    P_MU0,
    P_MU1,
    P_PS,
    P_PT,
    P_RATE,
    P_STROKE,
    P_UMAX,
    P_V0,
    P_VEPS,
    P_VS,
    P_W0,
    P_W1,
    P_WV,
    P_ZV,
    PlantParams,
)

Y_X, Y_V, Y_PA, Y_PB, Y_XV, Y_WV = range(6)  # per-actuator offsets (add 6 i)
Y_BIKE = 12
Y_ZS, Y_TH, Y_ZU0, Y_ZU1 = 12, 13, 14, 15  # velocities at +4
Y_SIZE = 20


@njit(cache=True, inline="always")
def _ssqrt(dp: float, dp_lin: float) -> float:
    """Signed orifice sqrt, linear (same value and slope-limited) for |dp| < dp_lin."""
    if dp >= dp_lin:
        return np.sqrt(dp)
    if dp <= -dp_lin:
        return -np.sqrt(-dp)
    return dp / np.sqrt(dp_lin)


@njit(cache=True, inline="always")
def _valve_flows(xv: float, pa: float, pb: float, p: np.ndarray) -> tuple[float, float]:
    """Flows into chamber A and out of chamber B [m^3/s] for spool opening xv (-1..1)."""
    ps, pt, kv, dpl, cn = p[P_PS], p[P_PT], p[P_KV], p[P_DPLIN], p[P_CNULL]
    if xv >= 0.0:
        qa = kv * xv * _ssqrt(ps - pa, dpl)
        qb = kv * xv * _ssqrt(pb - pt, dpl)
    else:
        qa = kv * xv * _ssqrt(pa - pt, dpl)
        qb = kv * xv * _ssqrt(ps - pb, dpl)
    # laminar null leakage of the lands: P -> port -> T
    qa += cn * (ps - pa) - cn * (pa - pt)
    qb -= cn * (ps - pb) - cn * (pb - pt)
    return qa, qb


@njit(cache=True, inline="always")
def _friction(v: float, p: np.ndarray) -> float:
    """Smooth Stribeck seal friction [N], opposing v.

    F = (F_c + (F_s - F_c) / (1 + (v / v_s)^2)) v / sqrt(v^2 + v_eps^2) + b v: the rational
    forms of the usual exp / tanh Stribeck curve (same shape, no transcendental calls).
    """
    fc, fs = p[P_FC], p[P_FS]
    if fc == 0.0 and p[P_BV] == 0.0:
        return 0.0
    vs = p[P_VS]
    ve = p[P_VEPS]
    r = v / vs
    level = fc + (fs - fc) / (1.0 + r * r)
    return level * v / np.sqrt(v * v + ve * ve) + p[P_BV] * v


@njit(cache=True, inline="always")
def _end_stop(x: float, v: float, p: np.ndarray) -> float:
    """Upward force of the end stops [N] (positive below 0, negative above the stroke)."""
    k, c, stroke = p[P_KSTOP], p[P_CSTOP], p[P_STROKE]
    if x < 0.0:
        return max(0.0, -k * x - c * v)
    if x > stroke:
        return min(0.0, -k * (x - stroke) - c * v)
    return 0.0


@njit(cache=True)
def _rhs(y: np.ndarray, uc: np.ndarray, p: np.ndarray, dy: np.ndarray) -> None:
    """dy = f(y, uc); uc (2,) applied valve commands [V]."""
    stroke = p[P_STROKE]
    bike = p[P_BIKE] != 0.0
    # --- motorcycle kinematics (deviations from static equilibrium) ---
    zs, th, zu0, zu1 = y[Y_ZS], y[Y_TH], y[Y_ZU0], y[Y_ZU1]
    zsd, thd, zu0d, zu1d = y[Y_ZS + 4], y[Y_TH + 4], y[Y_ZU0 + 4], y[Y_ZU1 + 4]
    lf, lr = p[P_LF], p[P_LR]
    tyre0 = 0.0
    tyre1 = 0.0
    if bike:
        x0 = y[Y_X] - 0.5 * stroke
        x1 = y[6 + Y_X] - 0.5 * stroke
        tyre0 = max(0.0, p[P_W0] + p[P_KT0] * (x0 - zu0) + p[P_CT] * (y[Y_V] - zu0d))
        tyre1 = max(0.0, p[P_W1] + p[P_KT1] * (x1 - zu1) + p[P_CT] * (y[6 + Y_V] - zu1d))
        d0 = zu0 - (zs + lf * th)
        d1 = zu1 - (zs - lr * th)
        d0d = zu0d - (zsd + lf * thd)
        d1d = zu1d - (zsd - lr * thd)
        fs0 = p[P_KS0] * d0 + p[P_CS0] * d0d
        fs1 = p[P_KS1] * d1 + p[P_CS1] * d1d
        for j in range(4):
            dy[Y_BIKE + j] = y[Y_BIKE + 4 + j]
        dy[Y_ZS + 4] = (fs0 + fs1) / p[P_MS]
        dy[Y_TH + 4] = (lf * fs0 - lr * fs1) / p[P_IS]
        dy[Y_ZU0 + 4] = (tyre0 - p[P_W0] - fs0) / p[P_MU0]
        dy[Y_ZU1 + 4] = (tyre1 - p[P_W1] - fs1) / p[P_MU1]
    else:
        for j in range(8):
            dy[Y_BIKE + j] = 0.0
    # --- actuators ---
    aa, ab, beta, v0, m = p[P_AA], p[P_AB], p[P_BETA], p[P_V0], p[P_MP]
    wv, zv, rate, umax = p[P_WV], p[P_ZV], p[P_RATE], p[P_UMAX]
    for i in range(2):
        o = 6 * i
        x, v, pa, pb, xv, w = y[o + Y_X], y[o + Y_V], y[o + Y_PA], y[o + Y_PB], y[o + Y_XV], y[o + Y_WV]
        tyre = tyre0 if i == 0 else tyre1
        force = aa * pa - ab * pb - _friction(v, p) - m * p[P_G] - tyre + _end_stop(x, v, p)
        qa, qb = _valve_flows(xv, pa, pb, p)
        qi = p[P_CIL] * (pa - pb)
        va = max(v0 + aa * x, 0.1 * v0)
        vb = max(v0 + ab * (stroke - x), 0.1 * v0)
        dy[o + Y_X] = v
        dy[o + Y_V] = force / m
        dy[o + Y_PA] = beta / va * (qa - aa * v - qi)
        dy[o + Y_PB] = beta / vb * (-qb + ab * v + qi)
        dy[o + Y_XV] = w
        acc = wv * wv * (uc[i] / umax - xv) - 2.0 * zv * wv * w
        if (w >= rate and acc > 0.0) or (w <= -rate and acc < 0.0):
            acc = 0.0
        dy[o + Y_WV] = acc


@njit(cache=True)
def _rk4_tick(
    y: np.ndarray, uc: np.ndarray, p: np.ndarray, dt: float, n_sub: int, k: np.ndarray, ytmp: np.ndarray
) -> None:
    """Advance y in place by one loop tick dt with n_sub RK4 sub-steps; k (4, Y_SIZE), ytmp (Y_SIZE,)."""
    h = dt / n_sub
    n = y.shape[0]
    rate = p[P_RATE]
    for _ in range(n_sub):
        _rhs(y, uc, p, k[0])
        for j in range(n):
            ytmp[j] = y[j] + 0.5 * h * k[0, j]
        _rhs(ytmp, uc, p, k[1])
        for j in range(n):
            ytmp[j] = y[j] + 0.5 * h * k[1, j]
        _rhs(ytmp, uc, p, k[2])
        for j in range(n):
            ytmp[j] = y[j] + h * k[2, j]
        _rhs(ytmp, uc, p, k[3])
        for j in range(n):
            y[j] += h / 6.0 * (k[0, j] + 2.0 * k[1, j] + 2.0 * k[2, j] + k[3, j])
        for i in range(2):
            o = 6 * i
            y[o + Y_PA] = max(y[o + Y_PA], 0.0)
            y[o + Y_PB] = max(y[o + Y_PB], 0.0)
            y[o + Y_WV] = min(max(y[o + Y_WV], -rate), rate)


def rhs(y: np.ndarray, u_v: np.ndarray, params: PlantParams | np.ndarray) -> np.ndarray:
    """dy/dt (Y_SIZE,) at state y (Y_SIZE,) with valve commands u_v (2,) [V] (for solve_ivp and tests)."""
    p = params.to_array() if isinstance(params, PlantParams) else np.asarray(params, dtype=float)
    dy = np.zeros(Y_SIZE)
    _rhs(np.asarray(y, dtype=float), np.asarray(u_v, dtype=float), p, dy)
    return dy


def integrate_ticks(
    y0: np.ndarray, u_v: np.ndarray, params: PlantParams, dt_s: float, n_sub: int
) -> np.ndarray:
    """Open-loop: states after each tick, (N+1, Y_SIZE), for commands u_v (N, 2) [V] held per tick."""
    if n_sub < 1:
        raise ValueError("n_sub must be >= 1")
    p = params.to_array()
    u = np.ascontiguousarray(u_v, dtype=float)
    out = np.empty((u.shape[0] + 1, Y_SIZE))
    y = np.array(y0, dtype=float)
    out[0] = y
    k = np.zeros((4, Y_SIZE))
    tmp = np.zeros(Y_SIZE)
    for n in range(u.shape[0]):
        _rk4_tick(y, u[n], p, dt_s, n_sub, k, tmp)
        out[n + 1] = y
    return out


def equilibrium_state(params: PlantParams, x0_m: tuple[float, float] | None = None) -> np.ndarray:
    """Static state: pistons at x0_m (default mid-stroke), at rest, carrying piston + bike weight.

    Chamber pressures balance the load with p_A + p_B = P_s (valve at null); the bike sits at
    its static equilibrium (all deviations 0). Returns (Y_SIZE,).
    """
    y = np.zeros(Y_SIZE)
    loads = params.static_tyre_loads_n()
    stroke = params.stroke_m
    for i in range(2):
        o = 6 * i
        x = stroke / 2 if x0_m is None else x0_m[i]
        load = params.moving_mass_kg * 9.81 + loads[i]
        # A_A p_A - A_B p_B = load and p_A + p_B = P_s
        ps = params.supply_pressure_pa
        pa = (load + params.area_b_m2 * ps) / (params.area_a_m2 + params.area_b_m2)
        y[o + Y_X] = x
        y[o + Y_PA] = pa
        y[o + Y_PB] = ps - pa
    if x0_m is not None and params.with_bike:
        # bike deviations follow the pistons so that the tyres keep their static load
        d = np.asarray(x0_m) - stroke / 2
        y[Y_ZU0], y[Y_ZU1] = d[0], d[1]
        arr = params.to_array()
        lf, lr = arr[P_LF], arr[P_LR]
        th = (d[0] - d[1]) / (lf + lr)
        y[Y_TH] = th
        y[Y_ZS] = d[0] - lf * th
    return y
