"""One tick of the real-rig loop, compiled: the simulated loop's composition without the plant.

Same per-tick contract as `rig_worker.sim.kernel` (rig_worker.safety.runtime): shape_reference
-> controller_step -> check_and_limit, the same controller and supervisor functions, called once
per tick from the link thread (numba dispatches from Python; nogil so the worker's other
threads run meanwhile). What differs from the simulated loop is only where `meas` comes from
(the newest MEASUREMENT frame) and where `u` goes (a COMMAND frame), plus two link rules:

- a fresh frame stamps `state[S_LINK_T]`; the supervisor's link watchdog trips (null) when
  none came for `limits[L_LINK_TIMEOUT_S]`;
- a rig fault reported in the status bits (e-stop, interlock open, its own stroke limit, its
  command watchdog, a sensor fault, hydraulics lost) latches TRIP_RIG_STATUS (null) with the
  supervisor's own `_latch`, before check_and_limit, so the valves are nulled in this tick.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rig_worker.controllers.layout import CS_THETA, CS_U_PREV
from rig_worker.controllers.step import controller_step
from rig_worker.safety.runtime import (
    CH_NONE,
    S_LINK_T,
    S_MODE,
    TRIP_RIG_STATUS,
    _latch,  # the supervisor's latch: rig-status trips latch, escalate and record like its detectors
    check_and_limit,
    shape_reference,
)


@njit(cache=True, nogil=True)
def link_tick(
    k: int,
    t: float,
    reference: np.ndarray,
    hold_m: np.ndarray,
    kind: int,
    cparams: np.ndarray,
    cstate: np.ndarray,
    sup_state: np.ndarray,
    limits: np.ndarray,
    meas: np.ndarray,
    fresh: bool,
    rig_fault: bool,
    status_bits: float,
    u_max: float,
    ref: np.ndarray,
    u: np.ndarray,
    rec_ref: np.ndarray,
    rec_meas: np.ndarray,
    rec_u: np.ndarray,
    rec_theta: np.ndarray,
) -> int:
    """Tick k at reference time t [s]: writes u (2,) [V] to send and the recording rows k; returns S_MODE.

    reference (N, 2, 4), meas (2, 3) the newest measurement (held when no fresh frame came),
    ref (2, 4) scratch; rec_ref/rec_meas (N, 2, 3), rec_u (N, 2), rec_theta (N, 2, 3).
    """
    if fresh:
        sup_state[S_LINK_T] = t
    for i in range(2):
        for j in range(4):
            ref[i, j] = reference[k, i, j]
    shape_reference(sup_state, limits, t, hold_m, ref)
    controller_step(kind, cparams, cstate, ref, meas, u)
    if rig_fault:
        _latch(sup_state, TRIP_RIG_STATUS, -1, t, status_bits, False, CH_NONE)
    check_and_limit(sup_state, limits, t, ref, meas, u)
    for i in range(2):
        if not np.isfinite(u[i]):
            u[i] = 0.0
        u[i] = min(max(u[i], -u_max), u_max)
        for j in range(3):
            rec_ref[k, i, j] = ref[i, j]
            rec_meas[k, i, j] = meas[i, j]
            rec_theta[k, i, j] = cstate[i, CS_THETA + j]
        rec_u[k, i] = u[i]
        cstate[i, CS_U_PREV] = u[i]  # what the valve gets: the identifier's input
    return int(sup_state[S_MODE])
