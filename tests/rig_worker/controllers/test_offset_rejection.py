"""Every tuned controller rejects a constant offset: a valve null bias of 2 % of full opening while holding still.

Oracle: without offset rejection (PID: no integrator; backstepping: no bias adaptation and no
integral action) the same controllers hold 13-70 um off on this rig, the steady error the bias
(and seal friction) forces through their proportional terms; with it the error is gone to
within the friction / quantisation floor."""

from __future__ import annotations

import numpy as np
import pytest

from rig_worker.controllers.presets import PRESETS
from rig_worker.plant.params import PlantParams
from rig_worker.sim.session import simulate
from tests.rig_worker.sim.refs import multisine

TUNED = ("pid", "pid-dp", "backstepping", "adaptive")


def _steady_error_um(spec: object, bias: float) -> np.ndarray:
    hold = multisine(duration_s=40.0, amplitude_m=0.0)  # integrators of the tuned PIDs: 5-14 s
    rig = PlantParams(double_rod=False, valve_null_bias=bias)  # the differential rig they were tuned on
    res = simulate(hold, rig, spec, seed=1)  # type: ignore[arg-type]
    assert res.status == "completed", res.reason
    e = res.recording.ref_x_m - res.recording.x_m
    return np.abs(np.mean(e[-1000:], axis=0)) * 1e6


def _without_rejection(name: str) -> object:
    spec = PRESETS[name]
    if spec.kind == "pid":
        return spec.with_gains(ki_v_m_s=0.0)
    return spec.with_gains(bias_gamma=0.0, integral_per_s2=0.0)


@pytest.mark.parametrize("bias", [0.02, -0.02])
@pytest.mark.parametrize("name", TUNED)
def test_a_null_bias_is_rejected_by_every_tuned_controller(name: str, bias: float) -> None:
    with_it = _steady_error_um(PRESETS[name], bias)
    without = _steady_error_um(_without_rejection(name), bias)
    assert np.all(without > 12.0), without  # the offset is there and matters
    assert np.all(with_it < 12.0), with_it
    assert np.all(with_it < 0.5 * without)
