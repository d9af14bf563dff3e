"""Plant equations: integrator vs solve_ivp, static equilibrium, hydraulic lock, leakage drift, oil-column mode, valve flow."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rig_worker.plant.model import Y_PA, Y_PB, Y_SIZE, Y_V, Y_X, equilibrium_state, integrate_ticks, rhs
from rig_worker.plant.params import PlantParams

NO_LEAK = dict(valve_null_leakage_m3_s=0.0, internal_leakage_m3_s_pa=0.0)


def _radau(params: PlantParams, y0: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """Reference solution: Radau at tight tolerances, the command held per tick like the loop does."""
    p = params.to_array()
    out = [y0]
    y = y0.copy()
    for n in range(u.shape[0]):
        sol = solve_ivp(
            lambda t, s, un=u[n]: rhs(s, un, p), (0.0, dt), y, method="Radau", rtol=1e-10, atol=1e-12
        )
        y = sol.y[:, -1]
        out.append(y)
    return np.array(out)


def test_rk4_matches_radau_on_a_short_case() -> None:
    # bike on, friction and leakage on, spool at +/-30 % (below its rate limit): 0.15 s at 1 kHz
    params = PlantParams()
    y0 = equilibrium_state(params)
    n = 150
    t = np.arange(n) * 1e-3
    u = np.stack([3.0 * np.sin(2 * np.pi * 12 * t), -2.0 * np.sin(2 * np.pi * 7 * t + 0.5)], axis=1)
    ref = _radau(params, y0, u, 1e-3)
    rk4 = integrate_ticks(y0, u, params, 1e-3, n_sub=4)
    motion = np.ptp(ref[:, [Y_X, 6 + Y_X]])
    err = np.max(np.abs(rk4[:, [Y_X, 6 + Y_X]] - ref[:, [Y_X, 6 + Y_X]]))
    assert motion > 5e-3  # the case does move
    assert err < 1e-4 * motion, err  # sub-micrometre: far below tracking errors of ~0.1 mm
    p_err = np.max(np.abs(rk4[:, [Y_PA, Y_PB]] - ref[:, [Y_PA, Y_PB]]))
    assert p_err < 1e-3 * params.supply_pressure_pa


def test_equilibrium_is_static_without_leakage() -> None:
    params = PlantParams(**NO_LEAK)
    dy = rhs(equilibrium_state(params), np.zeros(2), params)
    np.testing.assert_allclose(dy, np.zeros(Y_SIZE), atol=1e-6)


def test_hydraulic_lock_holds_position_with_valve_at_null() -> None:
    params = PlantParams(**NO_LEAK)
    y0 = equilibrium_state(params)
    y0[Y_V] = 0.05  # a knock: the oil column must catch it and hold
    out = integrate_ticks(y0, np.zeros((2000, 2)), params, 1e-3, 4)
    x = out[:, Y_X]
    # the locked oil spring (plus the tyre) stops it within a fraction of a millimetre, and it stays
    assert np.max(np.abs(x - x[0])) < 2e-4
    assert abs(out[-1, Y_V]) < 1e-4
    assert abs(out[-1, Y_X] - out[-500, Y_X]) < 2e-6


def test_leakage_makes_the_loaded_piston_sink_at_the_predicted_rate() -> None:
    params = PlantParams(with_bike=False, internal_leakage_m3_s_pa=0.0)
    y0 = equilibrium_state(params)
    out = integrate_ticks(y0, np.zeros((3000, 2)), params, 1e-3, 4)
    v_drift = (out[-1, Y_X] - out[-1001, Y_X]) / 1.0
    assert v_drift < 0  # the weight pushes it down through the leaking valve lands
    # laminar lands: Q_A = c (P_s - 2 p_A); quasi-static p_A - p_B = W / A  =>  v = -c W / A^2
    c = params.null_leak_conductance
    w = params.moving_mass_kg * 9.81
    expected = -c * w / params.area_a_m2**2
    assert v_drift == pytest.approx(expected, rel=0.05)


def test_oil_column_frequency_matches_the_closed_form() -> None:
    params = PlantParams(with_bike=False, imperfections=False, **NO_LEAK)
    y0 = equilibrium_state(params)
    y0[Y_PA] += 2e5  # pressure kick, valve at null
    out = integrate_ticks(y0, np.zeros((4000, 2)), params, 1e-4, 1)  # 10 kHz to see ~350 Hz
    x = out[:, Y_X] - out[:, Y_X].mean()
    spec = np.abs(np.fft.rfft(x * np.hanning(x.size)))
    f = np.fft.rfftfreq(x.size, 1e-4)
    f_peak = f[np.argmax(spec[1:]) + 1]
    assert f_peak == pytest.approx(params.hydraulic_natural_frequency_hz(), rel=0.02)


def test_open_valve_steady_velocity_follows_the_orifice_law() -> None:
    params = PlantParams(with_bike=False, imperfections=False, **NO_LEAK)
    y0 = equilibrium_state(params, (0.02, 0.02))
    out = integrate_ticks(y0, np.full((60, 2), 3.0), params, 1e-3, 4)
    v = out[-1, Y_V]
    pl = out[-1, Y_PA] - out[-1, Y_PB]
    # symmetric cylinder: each land drops (P_s - P_L) / 2; x_v = 0.3
    expected = (
        params.valve_coefficient * 0.3 * np.sqrt((params.supply_pressure_pa - pl) / 2) / params.area_a_m2
    )
    assert v == pytest.approx(expected, rel=0.01)


def test_parameter_factors_scale_f1_and_f3() -> None:
    p = PlantParams().with_factors(0.7, 1.2)
    np.testing.assert_allclose(p.true_over_nominal(), [0.7, 0.7, 0.84])
    with pytest.raises(ValueError):
        PlantParams(bulk_modulus_pa=-1.0)
    with pytest.raises(ValueError):
        replace(PlantParams(), io_delay_ticks=99)
