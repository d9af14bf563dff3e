"""PID with velocity feed-forward, the servo-hydraulic industry baseline, for one actuator.

u = Kp e + Ki int(e) + Kd d(e)/dt (first-order filtered) + Kff v_r, with conditional
integration (the integrator holds while the command is saturated in the same direction).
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
    PID_KD,
    PID_KFF,
    PID_KI,
    PID_KP,
    PIDS_ED,
    PIDS_EPREV,
    PIDS_INTEG,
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
        for j in range(3):
            s[CS_THETA + j] = 1.0
    alpha = p[PID_ALPHA]
    s[PIDS_ED] += alpha * ((e - s[PIDS_EPREV]) / dt - s[PIDS_ED])
    s[PIDS_EPREV] = e
    umax = p[CP_UMAX]
    u_no_i = p[PID_KP] * e + p[PID_KD] * s[PIDS_ED] + p[PID_KFF] * ref[1]
    integ = s[PIDS_INTEG] + e * dt
    u = u_no_i + p[PID_KI] * integ
    if (u > umax and e > 0.0) or (u < -umax and e < 0.0):
        u = u_no_i + p[PID_KI] * s[PIDS_INTEG]  # hold the integrator while saturated
    else:
        s[PIDS_INTEG] = integ
    u = min(max(u, -umax), umax)
    s[CS_U_PREV] = u
    return u
