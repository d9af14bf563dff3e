"""Valve imperfections against hand calculations: null bias and its slow drift."""

from __future__ import annotations

import numpy as np
import pytest

from rig_worker.plant.model import Y_V, Y_X, Y_XV, equilibrium_state, integrate_ticks
from rig_worker.plant.params import PlantParams

IDEAL = dict(
    with_bike=False,
    hose_volume_m3=0.0,
    coulomb_friction_n=0.0,
    viscous_friction_n_s_m=0.0,
    valve_null_leakage_m3_s=0.0,
    internal_leakage_m3_s_pa=0.0,
)


def _orifice_velocity(params: PlantParams, opening: float) -> float:
    """Steady piston speed at spool opening `opening` (signed) against the moving mass's weight."""
    aa, ab = params.chamber_area_a_m2, params.area_b_m2
    ps, pt, w = params.supply_pressure_pa, params.tank_pressure_pa, params.moving_mass_kg * 9.81
    k = params.valve_coefficient * abs(opening)
    if opening >= 0:
        return float(k * np.sqrt((aa * ps - ab * pt - w) / (aa**3 + ab**3)))
    return float(-k * np.sqrt((ab * ps - aa * pt + w) / (aa**3 + ab**3)))


@pytest.mark.parametrize("bias", [0.02, -0.015])
def test_null_bias_moves_the_piston_at_zero_command_like_that_opening(bias: float) -> None:
    params = PlantParams(valve_null_bias=bias, valve_null_drift=0.0, **IDEAL)
    out = integrate_ticks(equilibrium_state(params), np.zeros((500, 2)), params, 1e-3, 4)
    assert out[-1, Y_XV] == pytest.approx(bias, abs=1e-9)  # the spool sits at its hydraulic null
    v = (out[-1, Y_X] - out[-201, Y_X]) / 0.2
    assert v == pytest.approx(_orifice_velocity(params, bias), rel=0.01)
    assert abs(v) > 4e-3  # 1.5-2 % of a 60 l/min valve: mm/s, not a rounding error


def test_null_bias_drifts_as_a_slow_sine() -> None:
    bias, drift, period = 0.004, 0.006, 4.0
    params = PlantParams(
        valve_null_bias=bias, valve_null_drift=drift, valve_null_drift_period_s=period, **IDEAL
    )
    n = 4000
    out = integrate_ticks(equilibrium_state(params, (0.0625, 0.0625)), np.zeros((n, 2)), params, 1e-3, 4)
    t = np.arange(n + 1) * 1e-3
    opening = bias + drift * np.sin(2 * np.pi * t / period)
    np.testing.assert_allclose(out[:, Y_XV], opening, atol=5e-5)  # the spool follows within its ~3 ms lag
    # quasi-static: the piston's speed follows the drifting opening through the orifice law
    for k in (500, 1500, 2500, 3500):
        assert out[k, Y_V] == pytest.approx(_orifice_velocity(params, opening[k]), rel=0.02, abs=2e-4)


def test_an_ideal_rig_has_no_null_bias() -> None:
    params = PlantParams(imperfections=False, valve_null_bias=0.05, **IDEAL)
    out = integrate_ticks(equilibrium_state(params), np.zeros((200, 2)), params, 1e-3, 4)
    assert np.max(np.abs(out[:, Y_XV])) == 0.0
