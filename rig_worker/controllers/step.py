"""The one controller interface: a compiled step for both actuators, selected by an integer kind.

`controller_step(kind, params, state, ref, meas, u)` is called once per loop tick by the
compiled simulated loop and, unchanged, by a Python real-rig loop (numba dispatches from
Python too). params (2, CP_SIZE), state (2, CS_SIZE) float64, ref (2, 4) x, v, a, jerk
[m, m/s, m/s^2, m/s^3], meas (2, 3) x [m], p_A, p_B [Pa]; writes u (2,) [V].
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rig_worker.controllers.backstepping import _backstepping_step
from rig_worker.controllers.layout import KIND_BACKSTEPPING, KIND_PID
from rig_worker.controllers.pid import _pid_step


@njit(cache=True)
def controller_step(
    kind: int, params: np.ndarray, state: np.ndarray, ref: np.ndarray, meas: np.ndarray, u: np.ndarray
) -> None:
    for i in range(2):
        if kind == KIND_PID:
            u[i] = _pid_step(params[i], state[i], ref[i], meas[i])
        elif kind == KIND_BACKSTEPPING:
            u[i] = _backstepping_step(params[i], state[i], ref[i], meas[i])
        else:
            u[i] = np.nan  # unknown kind: the loop treats a non-finite command as a fault
