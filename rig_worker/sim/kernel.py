"""The compiled closed loop: sensors -> shape_reference -> controller -> check_and_limit -> DAC/delay -> plant.

One numba kernel advances up to N loop ticks of the two-actuator rig, following the per-tick
contract of `rig_worker.safety.runtime` exactly, and records the channels of a run. It stops
early when the supervisor ends the run (MODE_NULLED / MODE_FADED) or the loop becomes
numerically unstable (non-finite command or plant state), returning how far it got.

Speed: numba reference-counts every array a compiled function receives (an atomic increment
and decrement per array per call, which also stalls the pipeline). Its pruning pass removes
such pairs only in simple control flow, so the per-tick calls into the supervisor, the
controllers and the plant kept several dozen of them per tick: about three quarters of the
loop's time. The tick loop therefore works on borrowed views (`_borrowed`) of arrays that its
caller owns for the whole call, on which the reference counting is a no-op.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import cast

import numpy as np
from numba import njit
from numba.core import cgutils
from numba.extending import intrinsic

from rig_worker.controllers.layout import CS_THETA, CS_U_PREV
from rig_worker.controllers.step import controller_step
from rig_worker.plant.model import (
    Y_SIZE,
    Y_TH,
    Y_X,
    Y_ZS,
    Y_ZU0,
    Y_ZU1,
    _plant_tick,
    _push_history,
    plant_constants,
)
from rig_worker.plant.params import P_DELAY, P_XLAT
from rig_worker.plant.sensors import _measure, _output, _pressure_alpha
from rig_worker.safety.runtime import (
    MODE_FADED,
    MODE_NULLED,
    S_MODE,
    check_and_limit,
    shape_reference,
)

STATUS_RUNNING = 0  # all requested ticks done, the run can go on
STATUS_ENDED = 1  # the supervisor ended the run (trip nulled the valves or the fade finished)
STATUS_UNSTABLE = 2  # non-finite controller command or plant state: the simulation cannot go on

# the bike's velocity states recorded per tick (front / rear unsprung, sprung heave, pitch rate)
RESP_STATES = (Y_ZU0 + 4, Y_ZU1 + 4, Y_ZS + 4, Y_TH + 4)
RESP_SIZE = len(RESP_STATES)


@intrinsic
def _borrow(typingctx, array):
    def codegen(context, builder, signature, args):
        view = cgutils.create_struct_proxy(signature.return_type)(context, builder, value=args[0])
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        view.parent = cgutils.get_null_value(view.parent.type)
        return view._getvalue()

    return array(array), codegen


# The same array without an owner (meminfo NULL): numba's reference counting skips it. Only for
# arrays a caller keeps alive for as long as the view is used (the tick loop's arguments); the
# view must never be returned or stored. (The cast gives mypy the call signature njit code sees.)
_borrowed = cast(Callable[[np.ndarray], np.ndarray], _borrow)


@njit(cache=True)
def _closed_loop_kernel(
    k0: int,
    n_ticks: int,
    dt: float,
    n_sub: int,
    t_s: np.ndarray,
    reference: np.ndarray,
    noise: np.ndarray,
    y: np.ndarray,
    pfilt: np.ndarray,
    udelay: np.ndarray,
    plant: np.ndarray,
    kind: int,
    cparams: np.ndarray,
    cstate: np.ndarray,
    sup_state: np.ndarray,
    limits: np.ndarray,
    hold_m: np.ndarray,
    rec_ref: np.ndarray,
    rec_meas: np.ndarray,
    rec_u: np.ndarray,
    rec_theta: np.ndarray,
    rec_x_true: np.ndarray,
    rec_resp: np.ndarray,
) -> tuple[int, int]:
    """Run ticks k0 .. k0 + n_ticks - 1 of the run.

    t_s (N,), reference (N, 2, 4); noise (n_ticks, 6) standard normals of THIS chunk; y (Y_SIZE,), pfilt (2, 2),
    udelay (IO_ROWS, 2) the plant-side I/O state (rig_worker.plant.model.IO_*: the delay line of
    pending outputs, row 0 applied now, the valve's input stage, the position sensor's history)
    are plant-side state, updated in place. rec_* (N, ...) are written at rows k0.. : rec_ref (N, 2, 3) x, v, a after shaping,
    rec_meas (N, 2, 3) what the controller saw, rec_u (N, 2) command sent, rec_theta (N, 2, 3),
    rec_x_true (N, 2) true piston positions at the tick, rec_resp (N, RESP_SIZE) the bike's velocity
    states at the end of the tick (RESP_STATES; the session differentiates them into accelerations).
    Returns (ticks done, status).
    """
    # per-tick scratch, owned here while _tick_loop runs
    ref = np.empty((2, 4))
    meas = np.empty((2, 3))
    u = np.empty(2)
    applied = np.empty(2)
    k = np.zeros((4, Y_SIZE))
    ytmp = np.zeros(Y_SIZE)
    return _tick_loop(
        k0, n_ticks, dt, n_sub, t_s, reference, noise, y, pfilt, udelay, plant, kind, cparams, cstate, sup_state,
        limits, hold_m, rec_ref, rec_meas, rec_u, rec_theta, rec_x_true, rec_resp, ref, meas, u, applied, k, ytmp,
    )  # fmt: skip


@njit(cache=True)
def _tick_loop(
    k0: int,
    n_ticks: int,
    dt: float,
    n_sub: int,
    t_s: np.ndarray,
    reference: np.ndarray,
    noise: np.ndarray,
    y: np.ndarray,
    pfilt: np.ndarray,
    udelay: np.ndarray,
    plant: np.ndarray,
    kind: int,
    cparams: np.ndarray,
    cstate: np.ndarray,
    sup_state: np.ndarray,
    limits: np.ndarray,
    hold_m: np.ndarray,
    rec_ref: np.ndarray,
    rec_meas: np.ndarray,
    rec_u: np.ndarray,
    rec_theta: np.ndarray,
    rec_x_true: np.ndarray,
    rec_resp: np.ndarray,
    ref: np.ndarray,
    meas: np.ndarray,
    u: np.ndarray,
    applied: np.ndarray,
    k: np.ndarray,
    ytmp: np.ndarray,
) -> tuple[int, int]:
    """The loop of `_closed_loop_kernel`; ref (2, 4), meas (2, 3), u (2,), applied (2,), k (4, Y_SIZE), ytmp are scratch."""
    # the caller owns every array for the whole call: borrow those the per-tick calls receive
    noise, y, pfilt, plant = _borrowed(noise), _borrowed(y), _borrowed(pfilt), _borrowed(plant)
    cparams, cstate, sup_state = _borrowed(cparams), _borrowed(cstate), _borrowed(sup_state)
    limits, hold_m = _borrowed(limits), _borrowed(hold_m)
    ref, meas, u, applied = _borrowed(ref), _borrowed(meas), _borrowed(u), _borrowed(applied)
    k, ytmp = _borrowed(k), _borrowed(ytmp)
    delay = int(plant[P_DELAY])
    alpha = _pressure_alpha(plant, dt)
    c = plant_constants(plant)
    latency_ticks = plant[P_XLAT] / dt  # the position reading's age [ticks]
    udelay = _borrowed(udelay)
    for n in range(n_ticks):
        kk = k0 + n
        t = t_s[kk]
        _measure(y, udelay, latency_ticks, dt, plant, alpha, pfilt, noise[n], meas)
        for i in range(2):
            for j in range(4):
                ref[i, j] = reference[kk, i, j]
        shape_reference(sup_state, limits, t, hold_m, ref)
        controller_step(kind, cparams, cstate, ref, meas, u)
        unstable = not (np.isfinite(u[0]) and np.isfinite(u[1]))
        check_and_limit(sup_state, limits, t, ref, meas, u)  # trips (and nulls) on a non-finite u
        if unstable:
            u[0] = 0.0
            u[1] = 0.0
        for i in range(2):
            u[i] = _output(u[i], plant)
            for j in range(3):
                rec_ref[kk, i, j] = ref[i, j]
                rec_meas[kk, i, j] = meas[i, j]
                rec_theta[kk, i, j] = cstate[i, CS_THETA + j]
            rec_u[kk, i] = u[i]
            rec_x_true[kk, i] = y[6 * i + Y_X]
            # what the valve will get (after supervisor and DAC): the identifier's input
            cstate[i, CS_U_PREV] = u[i]
        # I/O delay: the command computed now reaches the valve `delay` ticks later
        for i in range(2):
            udelay[delay, i] = u[i]
            applied[i] = udelay[0, i]
        for d in range(delay):
            for i in range(2):
                udelay[d, i] = udelay[d + 1, i]
        if unstable:
            return n + 1, STATUS_UNSTABLE
        _plant_tick(y, applied, t, udelay, c, dt, n_sub, k, ytmp)
        for j in range(RESP_SIZE):
            rec_resp[kk, j] = y[RESP_STATES[j]]
        if latency_ticks > 0.0:
            _push_history(y, udelay)
        for j in range(Y_SIZE):
            if not np.isfinite(y[j]):
                return n + 1, STATUS_UNSTABLE
        mode = sup_state[S_MODE]
        if mode == MODE_NULLED or mode == MODE_FADED:  # noqa: SIM109 (numba: no tuple membership)
            return n + 1, STATUS_ENDED
    return n_ticks, STATUS_RUNNING
