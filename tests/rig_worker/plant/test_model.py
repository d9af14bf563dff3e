"""Plant equations: integrator vs solve_ivp, static equilibrium, hydraulic lock, leakage drift, oil-column mode, valve flow."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rig_worker.plant.model import Y_PA, Y_PB, Y_SIZE, Y_V, Y_X, equilibrium_state, integrate_ticks, rhs
from rig_worker.plant.params import PlantParams

# the valve and oil-column physics these tests hold: a rigid wheel pan on an ideal supply (the pan's
# mode and the shared supply: tests/rig_worker/plant/test_structure_supply.py)
RIGID = {"structural_mode_hz": 0.0, "pump_flow_m3_s": 0.0}

NO_LEAK = dict(
    hose_volume_m3=0.0,  # the hoses' slower, lightly damped column has its own test (test_timing.py)
    valve_null_leakage_m3_s=0.0,
    internal_leakage_m3_s_pa=0.0,
    valve_null_bias=0.0,
    valve_null_drift=0.0,
    **RIGID,
)


def _radau(params: PlantParams, y0: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """Reference solution: Radau at tight tolerances, the command held per tick like the loop does
    (with a fractional I/O delay f the previous command for the tick's first f dt; the valve's
    threshold and hysteresis must be off: rhs takes the commanded opening as it is)."""
    assert params.valve_threshold == 0.0 and params.valve_hysteresis == 0.0
    p = params.to_array()
    f = params.io_delay_fraction
    out = [y0]
    y = y0.copy()
    previous = np.zeros(2)
    for n in range(u.shape[0]):
        t0 = n * dt
        for a, b, un in ((0.0, f * dt, previous), (f * dt, dt, u[n])):
            if b > a:
                sol = solve_ivp(
                    lambda t, s, un=un, t0=t0: rhs(s, un, p, t0),
                    (a, b),
                    y,
                    method="Radau",
                    rtol=1e-10,
                    atol=1e-12,
                )
                y = sol.y[:, -1]
        previous = u[n]
        out.append(y)
    return np.array(out)


def test_rk4_matches_radau_on_a_short_case() -> None:
    # bike on, friction, leakage, null bias, hoses and the half-tick I/O delay on, spool at +/-30 %
    # (below its rate limit): 0.15 s at 1 kHz
    # (the rod-end joint's free play is a kink Radau crawls through: the pan's spring stays in, linear)
    # (rigid pan: the piston alone on its oil column, 560-880 Hz, is not resolved to this bound at
    # n_sub=4; benchmarks/control.py reports that integration error with the pan on)
    params = PlantParams(valve_threshold=0.0, valve_hysteresis=0.0, **RIGID)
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


@pytest.mark.parametrize("double_rod", [False, True])
def test_null_leakage_moves_the_piston_at_the_predicted_rate(double_rod: bool) -> None:
    """Valve at null, laminar lands: a double-rod cylinder sinks under its weight; the paper's
    differential one rises, since equal null pressures push the larger cap area harder."""
    params = PlantParams(
        with_bike=False, internal_leakage_m3_s_pa=0.0, imperfections=False, double_rod=double_rod
    )
    y0 = equilibrium_state(params)
    out = integrate_ticks(y0, np.zeros((3000, 2)), params, 1e-3, 4)
    v_drift = (out[-1, Y_X] - out[-1001, Y_X]) / 1.0
    # steady laminar lands: A_A v = c (S - 2 p_A), -A_B v = c (S - 2 p_B), S = P_s + P_t,
    # A_A p_A - A_B p_B = W  =>  v = c ((A_A - A_B) S - 2 W) / (A_A^2 + A_B^2)
    c = params.null_leak_conductance
    w = params.moving_mass_kg * 9.81
    aa, ab = params.chamber_area_a_m2, params.area_b_m2
    s = params.supply_pressure_pa + params.tank_pressure_pa
    expected = c * ((aa - ab) * s - 2 * w) / (aa**2 + ab**2)
    assert (v_drift > 0) == (not double_rod)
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


@pytest.mark.parametrize("double_rod", [False, True])
@pytest.mark.parametrize("command_v", [3.0, -3.0, 10.0, -10.0])
def test_open_valve_steady_velocity_follows_the_orifice_law_per_direction(
    double_rod: bool, command_v: float
) -> None:
    """Steady speed at a fixed opening x against the weight W (no friction): meter-in and meter-out
    lands, Q_in = K x sqrt(dp_in) = A_in v, Q_out = K x sqrt(dp_out) = A_out v, force balance:
    extending v^2 = (K x)^2 (A_A P_s - A_B P_t - W) / (A_A^3 + A_B^3),
    retracting v^2 = (K x)^2 (A_B P_s - A_A P_t + W) / (A_A^3 + A_B^3)."""
    params = PlantParams(
        with_bike=False, imperfections=False, double_rod=double_rod, tank_pressure_pa=3e5, **NO_LEAK
    )
    start = 0.01 if command_v > 0 else 0.115
    y0 = equilibrium_state(params, (start, start))
    out = integrate_ticks(y0, np.full((40, 2), command_v), params, 1e-3, 4)
    v = out[-1, Y_V]
    aa, ab = params.chamber_area_a_m2, params.area_b_m2
    ps, pt, w = params.supply_pressure_pa, params.tank_pressure_pa, params.moving_mass_kg * 9.81
    kx = params.valve_coefficient * abs(command_v) / params.output_max_v
    if command_v > 0:
        expected = kx * np.sqrt((aa * ps - ab * pt - w) / (aa**3 + ab**3))
    else:
        expected = -kx * np.sqrt((ab * ps - aa * pt + w) / (aa**3 + ab**3))
    assert v == pytest.approx(expected, rel=0.01)
    if not double_rod:  # the symmetric valve on the 1.96 area ratio: retracting is the slower direction
        ratio = np.sqrt((aa * ps - ab * pt - w) / (ab * ps - aa * pt + w))
        assert ratio == pytest.approx(np.sqrt(aa / ab), rel=0.03)


def test_parameter_factors_scale_f1_and_f3() -> None:
    p = PlantParams(hose_volume_m3=0.0).with_factors(0.7, 1.2)  # hoses: their own modulus does not scale
    np.testing.assert_allclose(p.true_over_nominal(), [0.7, 0.7, 0.84])
    with pytest.raises(ValueError):
        PlantParams(bulk_modulus_pa=-1.0)
    with pytest.raises(ValueError):
        replace(PlantParams(), io_delay_ticks=99)
