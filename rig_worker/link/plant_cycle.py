"""One cycle of the emulated rig's plant, compiled: sample the sensors, then integrate one period.

In its own small module so that the numba cache of this kernel (a minute to compile on a busy
machine) survives edits to the emulator's Python code.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rig_worker.plant.model import _null_drift, _rk4_tick, _spool_target, plant_constants
from rig_worker.plant.sensors import _measure

N_SUB = 4  # RK4 sub-steps per cycle, as the simulated rig (rig_worker.sim.session.DEFAULT_SUBSTEPS)


@njit(cache=True)
def _cycle(
    y: np.ndarray,
    p: np.ndarray,
    alpha: float,
    pfilt: np.ndarray,
    noise: np.ndarray,
    meas: np.ndarray,
    u_applied: np.ndarray,
    t: float,
    dt: float,
    k: np.ndarray,
    ytmp: np.ndarray,
) -> None:
    """Sample the sensors of y (meas (2, 3)), then integrate y over one cycle with u_applied (2,) [V]
    from time t [s] (the valve's null drift depends on it)."""
    # no position latency, no valve input stage (threshold/hysteresis) or fractional delay here: the
    # emulator keeps no plant-side I/O state (rig_worker.plant.model.IO_*); all default to 0
    _measure(y, ytmp.reshape((ytmp.size, 1)), 0.0, dt, p, alpha, pfilt, noise, meas)
    c = plant_constants(p)
    umax, drift = c.valve.output_max_v, _null_drift(t, c.valve)
    target = (
        _spool_target(u_applied[0] / umax, drift, c.valve),
        _spool_target(u_applied[1] / umax, drift, c.valve),
    )
    _rk4_tick(y, target, c, dt, N_SUB, k, ytmp)
