"""The one controller interface: a compiled step for both actuators, selected by an integer kind.

`controller_step(kind, params, state, ref, meas, u)` is called once per loop tick by the
compiled simulated loop and, unchanged, by a Python real-rig loop (numba dispatches from
Python too). params (2, CP_SIZE), state (2, CS_SIZE) float64, ref (2, 4) x, v, a, jerk
[m, m/s, m/s^2, m/s^3], meas (2, 3) x [m], p_A, p_B [Pa]; writes u (2,) [V].

With params[:, CP_LEAD] = tau > 0 the law is fed the reference tau ahead (Taylor expansion
from the analytic x, v, a, jerk): a preview that cancels a known loop lag (valve + I/O delay).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rig_worker.controllers.backstepping import _backstepping_step
from rig_worker.controllers.layout import CP_LEAD, KIND_BACKSTEPPING, KIND_PID
from rig_worker.controllers.pid import _pid_step


@njit(cache=True, inline="always")
def _lead(ref: np.ndarray, tau: float, out: np.ndarray) -> None:
    """out (4,) = x_r and its derivatives at t + tau, third-order Taylor from x, v, a, jerk (4,)."""
    x, v, a, j = ref[0], ref[1], ref[2], ref[3]
    out[0] = x + tau * (v + tau * (a / 2.0 + tau * j / 6.0))
    out[1] = v + tau * (a + tau * j / 2.0)
    out[2] = a + tau * j
    out[3] = j


@njit(cache=True)
def controller_step(
    kind: int, params: np.ndarray, state: np.ndarray, ref: np.ndarray, meas: np.ndarray, u: np.ndarray
) -> None:
    for i in range(2):
        if params[i, CP_LEAD] != 0.0:
            r = np.empty(4)
            _lead(ref[i], params[i, CP_LEAD], r)
        else:
            r = ref[i]
        if kind == KIND_PID:
            u[i] = _pid_step(params[i], state[i], r, meas[i])
        elif kind == KIND_BACKSTEPPING:
            u[i] = _backstepping_step(params[i], state[i], r, meas[i])
        else:
            u[i] = np.nan  # unknown kind: the loop treats a non-finite command as a fault
