"""Adaptive backstepping position control of one actuator (paper Eq. 8-16, consistent derivation in
../shared/paper/NOTES.md, outside the repository).

States x1 = x_p, x2 = v_p, x3 = P_L = p_A - alpha p_B (alpha = A_B / A_A: the load pressure of a
differential cylinder, whose force is A_A p_A - A_B p_B = A x3 with A = A_A); model M x2' = A x3 - F,
x3' = f1 x2 + f2 x3 + f3 s(u) u, with the direction-dependent valve term

    s(u) = k_A sqrt(dp_A) + k_B sqrt(dp_B),   u >= 0: dp_A = P_s - p_A, dp_B = p_B - P_T
                                              u <  0: dp_A = p_A - P_T, dp_B = P_s - p_B
    k_A = V_t / (2 sqrt 2 V_A0),  k_B = alpha V_t / (2 sqrt 2 V_B0),  V_t = V_A0 + V_B0

(from p_A' = beta / V_A (Q_A - A_A v), p_B' = beta / V_B (A_B v - Q_B) and x3' = p_A' - alpha p_B',
the chamber volumes at mid-stroke; f1 = -beta (A_A / V_A0 + alpha A_B / V_B0),
f3 = 4 beta K_v / (u_max sqrt 2 V_t): extending and retracting see different gains). For the
double-rod cylinder (alpha = 1, V_A0 = V_B0, p_A + p_B = P_s) s(u) = sqrt(P_s - sign(u) x3), the
paper's Eq. 6. With e = x_r - x1:

    phi1 = x_r' + k1 e,                 z1 = phi1 - x2
    phi2 = (M/A)(x_r'' + k1 (x_r' - x2) + k2 z1 + e) + F/A,      z2 = phi2 - x3
    phi2' = (M/A)(x_r''' + k1 (x_r'' - a) + k2 z1' + e'),  a = (A x3 - F)/M, e' = x_r' - x2,
                                                            z1' = x_r'' + k1 e' - a
    u = (phi2' - f1^ x2 - f2^ x3 + k3 z2 + (A/M) z1) / (f3^ s(u))

so that e' = -k1 e + z1, z1' = -k2 z1 - e + (A/M) z2, z2' = -k3 z2 - (A/M) z1 - sum f~_i r_i
with regressors r = (x2, x3, s(u) u), and V = (e^2 + z1^2 + z2^2)/2 +
sum f~_i^2 / (2 Gamma_i) decreases with f_i^' = -Gamma_i r_i z2 (Eq. 16). The estimates are
normalised, theta_i = f_i^ / f_i,nom, with Gamma_i = gamma_i f_i,nom^2 / P_s^2, and projected
onto [lo_i, hi_i] (theta_3 stays away from 0). sign(u) is solved exactly: the numerator's sign
decides the branch, since f3^ sqrt(.) > 0.

The discrete-time step (`_backstepping_step`) feeds the law with measured, sampled signals:
x1 = measured position, x3 = measured P_L, x2 from an observer (model-free differentiator or
an extended-state observer that also estimates the load force), and optionally compensates a
first-order valve lag with a command-filtered derivative (the extensions of docs/simulation.md).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rig_worker.controllers.identifier import identifier_step
from rig_worker.controllers.layout import (
    BS_ADAPT_VMIN,
    BS_ALPHA,
    BS_AREA,
    BS_BMAX,
    BS_DEADZONE,
    BS_DESIRED,
    BS_DIST,
    BS_F0,
    BS_F1N,
    BS_F2N,
    BS_F3N,
    BS_G1,
    BS_GB,
    BS_HI,
    BS_K1,
    BS_K2,
    BS_K3,
    BS_KI,
    BS_KSA,
    BS_KSB,
    BS_LO,
    BS_MASS,
    BS_OBS,
    BS_PF_B0,
    BS_PS,
    BS_PT,
    BS_SIGMA,
    BS_TAUV,
    BS_THRATE,
    BS_THSIGMA,
    BS_WCF,
    BS_WOBS,
    BSS_BIAS,
    BSS_CF,
    BSS_CFD,
    BSS_CORR,
    BSS_DH,
    BSS_E,
    BSS_F0,
    BSS_INT,
    BSS_PF_Z,
    BSS_UD,
    BSS_VH,
    BSS_VR2,
    BSS_XH,
    BSS_Z1,
    BSS_Z2,
    CP_DT,
    CP_UMAX,
    CS_INIT,
    CS_THETA,
    CS_U_PREV,
    ID_FEED,
    ID_ON,
)

ADAPT_WINDOW_S = 0.5  # averaging time of the reference-velocity excitation gate [s]


@njit(cache=True, inline="always")
def _pressure_filter(p: np.ndarray, s: np.ndarray, x: float) -> float:
    """One tick of the load-pressure feedback filter (biquad at BS_PF_B0, DF2T states at BSS_PF_Z)."""
    b0 = p[BS_PF_B0]
    if b0 == 0.0:
        return x
    y = b0 * x + s[BSS_PF_Z]
    s[BSS_PF_Z] = p[BS_PF_B0 + 1] * x - p[BS_PF_B0 + 3] * y + s[BSS_PF_Z + 1]
    s[BSS_PF_Z + 1] = p[BS_PF_B0 + 2] * x - p[BS_PF_B0 + 4] * y
    return y


@njit(cache=True)
def _backstepping_law(
    xr: float,
    xr1: float,
    xr2: float,
    xr3: float,
    x1: float,
    x2: float,
    x3: float,
    v_flow: float,
    load_n: float,
    th1: float,
    th2: float,
    th3: float,
    p: np.ndarray,
    pa: float,
    pb: float,
    integ: float = 0.0,
) -> tuple[float, float, float, float, float, float, float]:
    """Continuous-time law: returns u [V], e, z1, z2, r1 = v_flow, r2 = x3 and s(u) (module docstring).

    x3 = pa - alpha pb is the load pressure; pa, pb the chamber pressures (for s(u)).

    v_flow is the velocity in the flow term f1^ v (and regressor r1): x2 in the paper's law;
    x_r' in the desired-compensation variant. The third regressor of Eq. 16 is
    r3 = s(u) u.
    """
    k1, k2, k3 = p[BS_K1], p[BS_K2], p[BS_K3]
    area, mass, ps = p[BS_AREA], p[BS_MASS], p[BS_PS]
    f1 = th1 * p[BS_F1N]
    f2 = th2 * p[BS_F2N]
    f3 = th3 * p[BS_F3N]
    e = xr - x1
    e1 = xr1 - x2
    ki = p[BS_KI]
    z1 = xr1 + k1 * e + ki * integ - x2
    phi2 = mass / area * (xr2 + k1 * e1 + ki * e + k2 * z1 + e) + load_n / area
    z2 = phi2 - x3
    acc = (area * x3 - load_n) / mass
    z1d = xr2 + k1 * e1 + ki * e - acc
    phi2d = mass / area * (xr3 + k1 * (xr2 - acc) + ki * e1 + k2 * z1d + e1)
    num = phi2d - f1 * v_flow - f2 * x3 + k3 * z2 + area / mass * z1
    floor = 0.005 * ps
    if num >= 0.0:
        dpa, dpb = ps - pa, pb - p[BS_PT]
    else:
        dpa, dpb = pa - p[BS_PT], ps - pb
    s = p[BS_KSA] * np.sqrt(max(dpa, floor)) + p[BS_KSB] * np.sqrt(max(dpb, floor))
    u = num / (f3 * s)
    return u, e, z1, z2, v_flow, x3, s


@njit(cache=True, inline="always")
def law_theta(p: np.ndarray, s: np.ndarray, j: int) -> float:
    """The law's normalised f_j (j = 0, 1, 2) for one actuator's params p and state s.

    Identifier off: theta_j, adapted by Eq. 16. Identifier on: theta_j holds the identifier's
    physical estimate and Eq. 16 adapts a correction c_j (what tracking wants beyond the physics:
    the law ignores the valve dynamics), starting at 1; the law uses theta_j c_j when the
    identifier feeds it, c_j alone when it only monitors (theta_initial then warm-starts the
    identifier only).
    """
    if p[ID_ON] == 0.0:
        return s[CS_THETA + j]
    if p[ID_FEED] == 0.0:
        return s[BSS_CORR + j]
    # both factors are projected; so is their product (the law never leaves the physical bounds)
    return min(max(s[CS_THETA + j] * s[BSS_CORR + j], p[BS_LO + j]), p[BS_HI + j])


def law_parameters(params: np.ndarray, state: np.ndarray) -> np.ndarray:
    """(2, 3) normalised f1, f2, f3 the law is using now, per actuator (see `law_theta`)."""
    return np.array([[law_theta(params[i], state[i], j) for j in range(3)] for i in range(2)])


@njit(cache=True)
def _backstepping_step(p: np.ndarray, s: np.ndarray, ref: np.ndarray, meas: np.ndarray) -> float:
    """One loop tick for one actuator: ref (4,) x, v, a, jerk; meas (3,) x, p_A, p_B. Returns u [V]."""
    dt = p[CP_DT]
    area, mass = p[BS_AREA], p[BS_MASS]
    xm = meas[0]
    pl = meas[1] - p[BS_ALPHA] * meas[2]
    if s[CS_INIT] == 0.0:
        s[CS_INIT] = 1.0
        s[BSS_XH] = xm
        s[BSS_VH] = ref[1]
        s[BSS_DH] = 0.0
        f0 = p[BS_F0]
        s[BSS_F0] = area * pl if np.isnan(f0) else f0
        s[BSS_CF] = 0.0
        s[BSS_CFD] = 0.0
        s[BSS_UD] = 0.0
        s[BSS_BIAS] = 0.0
        s[BSS_INT] = 0.0
        for j in range(3):
            s[BSS_CORR + j] = 1.0
        # the pressure filter at rest on the first reading (unity DC gain: z1 = (1 - b0) x, z2 = (b2 - a2) x)
        s[BSS_PF_Z] = (1.0 - p[BS_PF_B0]) * pl
        s[BSS_PF_Z + 1] = (p[BS_PF_B0 + 2] - p[BS_PF_B0 + 4]) * pl
    f0 = s[BSS_F0]
    if p[ID_ON] != 0.0:
        identifier_step(p, s, xm, pl, s[CS_U_PREV])
    # the law feeds back the filtered load pressure (the identifier and the observer's model see the
    # raw one): a lightly damped structural mode in the pressure would otherwise close a loop through
    # k3 z2 and the acceleration term of phi2' above the valve's bandwidth
    plf = _pressure_filter(p, s, pl)
    # --- velocity (and load) estimate from the measured position and pressure ---
    w = p[BS_WOBS]
    r = xm - s[BSS_XH]
    if p[BS_OBS] != 0.0:
        acc_model = (area * pl - f0) / mass + s[BSS_DH]
        s[BSS_XH] += dt * (s[BSS_VH] + 3.0 * w * r)
        s[BSS_VH] += dt * (acc_model + 3.0 * w * w * r)
        s[BSS_DH] += dt * (w * w * w * r)
    else:
        s[BSS_XH] += dt * (s[BSS_VH] + 2.0 * 0.8 * w * r)
        s[BSS_VH] += dt * (w * w * r)
    vh = s[BSS_VH]
    load = f0
    if p[BS_DIST] != 0.0 and p[BS_OBS] != 0.0:
        load = f0 - mass * s[BSS_DH]
    adapted = BSS_CORR if p[ID_ON] != 0.0 else CS_THETA
    th1, th2, th3 = law_theta(p, s, 0), law_theta(p, s, 1), law_theta(p, s, 2)
    v_flow = ref[1] if p[BS_DESIRED] != 0.0 else vh
    ud, e, z1, z2, r1, r2, sq = _backstepping_law(
        ref[0],
        ref[1],
        ref[2],
        ref[3],
        xm,
        vh,
        plf,
        v_flow,
        load,
        th1,
        th2,
        th3,
        p,
        meas[1],
        meas[2],
        s[BSS_INT],
    )
    s[BSS_INT] += dt * e  # integral action: the position error's own integrator (friction, load offsets)
    umax = p[CP_UMAX]
    # --- valve-offset adaptation: x3' = ... + f3 s (u + b) with an unknown constant b (null bias);
    # u = u_law - b^ and b^' = -Gamma_b f3 s z2 cancel its term in V' (integral action on z2,
    # which holds the position error). Always on (an offset matters most at rest); sigma leakage
    # and a projection bound keep it from drifting on noise.
    u_law = min(max(ud, -umax), umax)
    gb = p[BS_GB]
    if gb > 0.0:
        b = s[BSS_BIAS] + dt * (-gb * p[BS_F3N] * sq * z2 / (p[BS_PS] * p[BS_PS]) - p[BS_SIGMA] * s[BSS_BIAS])
        bmax = p[BS_BMAX]
        s[BSS_BIAS] = min(max(b, -bmax), bmax)
        ud -= s[BSS_BIAS]
    ud = min(max(ud, -umax), umax)
    # --- adaptation (Eq. 16, normalised), with projection onto the physical bounds ---
    ps = p[BS_PS]
    # no adaptation while the reference rests (hold, fades, quiet road): without excitation the
    # gradient law drifts on sensor noise until the loop gain it implies is unstable
    s[BSS_VR2] += dt / ADAPT_WINDOW_S * (ref[1] * ref[1] - s[BSS_VR2])
    vmin = p[BS_ADAPT_VMIN]
    # robust adaptation: dead zone on small z2, excitation gate, sigma leakage towards the design
    # model (theta = 1), a bound on the rate and projection onto the physical bounds
    adapting = abs(z2) > p[BS_DEADZONE] and s[BSS_VR2] >= vmin * vmin
    sigma, rate = p[BS_THSIGMA], p[BS_THRATE]
    rr = (r1, r2, sq * u_law)  # f3 multiplies the law's command; the offset is b's
    fn = (p[BS_F1N], p[BS_F2N], p[BS_F3N])
    for j in range(3):
        g = p[BS_G1 + j]
        if g > 0.0:
            th = s[adapted + j]
            d = -g * fn[j] * rr[j] * z2 / (ps * ps) if adapting else 0.0
            d -= sigma * (th - 1.0)
            if rate > 0.0:
                d = min(max(d, -rate), rate)
            s[adapted + j] = min(max(th + dt * d, p[BS_LO + j]), p[BS_HI + j])
    s[BSS_E] = e
    s[BSS_Z1] = z1
    s[BSS_Z2] = z2
    s[BSS_UD] = ud
    # --- valve-lag compensation: u_c = u_d + tau_v d/dt(u_d), derivative from a command filter ---
    tau = p[BS_TAUV]
    u = ud
    if tau > 0.0:
        wc = p[BS_WCF]
        # critically damped 2nd-order filter, semi-implicit Euler
        cf, cfd = s[BSS_CF], s[BSS_CFD]
        cfd += dt * (wc * wc * (ud - cf) - 2.0 * wc * cfd)
        cf += dt * cfd
        s[BSS_CF], s[BSS_CFD] = cf, cfd
        u = ud + tau * cfd
    u = min(max(u, -umax), umax)
    s[CS_U_PREV] = u
    return u
