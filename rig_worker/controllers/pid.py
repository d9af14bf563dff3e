"""PID with velocity (and acceleration) feed-forward and delta-P feedback, the servo-hydraulic industry baseline.

u = Kp e + Ki int(e) + Kd d(e)/dt (first-order filtered) + Kff v_r + Kaff a_r - Kdp HP(P_L),
with conditional integration (the integrator holds while the command is saturated in the
same direction). P_L = p_A - alpha p_B is the measured load pressure (alpha = A_B / A_A from
the datasheet) and HP a first-order high-pass (corner PID_WDP) so that only its dynamic part
is fed back: the pressure-feedback loop of a commercial servo controller ("delta-P"), which
damps the oil column and the wheel-pan resonance. Kaff = Kdp = 0 is the plain PID + FF.
The integrator is the offset rejection (valve null bias, load changes).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rig_worker.controllers.layout import (
    CP_DT,
    CP_UMAX,
    CS_INIT,
    CS_THETA,
    CS_U_PREV,
    PID_ALPHA,
    PID_ALPHA_AREA,
    PID_KAFF,
    PID_KD,
    PID_KDP,
    PID_KFF,
    PID_KI,
    PID_KP,
    PID_WDP,
    PIDS_ED,
    PIDS_EPREV,
    PIDS_INTEG,
    PIDS_PLF,
)


@njit(cache=True)
def _pid_step(p: np.ndarray, s: np.ndarray, ref: np.ndarray, meas: np.ndarray) -> float:
    """One loop tick: ref (4,) x, v, a, jerk; meas (3,) x, p_A, p_B. Returns u [V]."""
    dt = p[CP_DT]
    e = ref[0] - meas[0]
    if s[CS_INIT] == 0.0:
        s[CS_INIT] = 1.0
        s[PIDS_EPREV] = e
        s[PIDS_ED] = 0.0
        s[PIDS_INTEG] = 0.0
        s[PIDS_PLF] = meas[1] - p[PID_ALPHA_AREA] * meas[2]
        for j in range(3):
            s[CS_THETA + j] = 1.0
    alpha = p[PID_ALPHA]
    s[PIDS_ED] += alpha * ((e - s[PIDS_EPREV]) / dt - s[PIDS_ED])
    s[PIDS_EPREV] = e
    umax = p[CP_UMAX]
    u_no_i = p[PID_KP] * e + p[PID_KD] * s[PIDS_ED] + p[PID_KFF] * ref[1] + p[PID_KAFF] * ref[2]
    kdp = p[PID_KDP]
    if kdp != 0.0:
        pl = meas[1] - p[PID_ALPHA_AREA] * meas[2]
        s[PIDS_PLF] += (1.0 - np.exp(-p[PID_WDP] * dt)) * (pl - s[PIDS_PLF])
        u_no_i -= kdp * (pl - s[PIDS_PLF])
    integ = s[PIDS_INTEG] + e * dt
    u = u_no_i + p[PID_KI] * integ
    if (u > umax and e > 0.0) or (u < -umax and e < 0.0):
        u = u_no_i + p[PID_KI] * s[PIDS_INTEG]  # hold the integrator while saturated
    else:
        s[PIDS_INTEG] = integ
    u = min(max(u, -umax), umax)
    s[CS_U_PREV] = u
    return u
