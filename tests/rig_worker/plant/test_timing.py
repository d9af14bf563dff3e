"""Valve input stage (threshold, hysteresis), fractional I/O delay, position-sensor latency, hose compliance:
each against an independent oracle."""

from __future__ import annotations

import numpy as np
import pytest

from rig_worker.controllers.presets import preset
from rig_worker.plant.model import Y_PA, Y_X, Y_XV, equilibrium_state, integrate_ticks
from rig_worker.plant.params import PlantParams
from rig_worker.sim.session import simulate
from tests.rig_worker.sim.refs import multisine

QUIET = dict(
    with_bike=False,
    valve_null_bias=0.0,
    valve_null_drift=0.0,
    valve_null_leakage_m3_s=0.0,
    internal_leakage_m3_s_pa=0.0,
    coulomb_friction_n=0.0,
    viscous_friction_n_s_m=0.0,
)


def _spool(params: PlantParams, u: np.ndarray) -> np.ndarray:
    """Spool opening after each tick for commands u (N,) [V] on both actuators."""
    y0 = equilibrium_state(params)
    return integrate_ticks(y0, np.stack([u, u], axis=1), params, 1e-3, 4)[1:, Y_XV]


def test_hysteresis_is_a_play_of_its_width() -> None:
    """A slow triangle of +/-2 %: at the same command the spool stands h apart going up and down."""
    h = 0.004
    params = PlantParams(valve_hysteresis=h, valve_threshold=0.0, io_delay_fraction=0.0, **QUIET)
    n = 4000
    tri = 0.02 * np.interp(np.arange(n), [0, 1000, 3000, 4000], [0, 1, -1, 0])  # fraction of full command
    xv = _spool(params, 10.0 * tri)
    up, down = 500, 1500  # tri = +0.01 going up (t = 0.5 s) and going down (t = 1.5 s)
    assert tri[up] == pytest.approx(tri[down])
    assert xv[down] - xv[up] == pytest.approx(h, abs=1e-4)  # the spool lags ~3 ms: 6e-5 of opening
    assert xv[up] == pytest.approx(tri[up] - h / 2, abs=1e-4)


def test_threshold_lets_the_spool_move_only_in_steps() -> None:
    """A slow ramp: the spool's target moves in steps of the threshold, nothing in between."""
    t_hold = 0.002
    params = PlantParams(valve_threshold=t_hold, valve_hysteresis=0.0, io_delay_fraction=0.0, **QUIET)
    n = 3000
    ramp = np.linspace(0.0, 0.01, n)
    xv = _spool(params, 10.0 * ramp)
    settled = xv[np.arange(n) % 500 == 499]  # well after each step (a step every 0.2 s)
    levels = np.round(settled / t_hold) * t_hold
    np.testing.assert_allclose(settled, levels, atol=2e-5)  # the spool rests on threshold steps
    # and a reversal smaller than the threshold does not move it at all
    wiggle = 10.0 * (0.005 + 0.0015 * np.sin(np.linspace(0, 6 * np.pi, 2000)))
    xs = _spool(params, np.r_[np.full(300, 50e-3), wiggle])  # 0.5 % then +/-0.15 % around it
    assert np.ptp(xs[600:]) < 1e-6


def test_the_fractional_delay_is_the_integer_delay_at_twice_the_rate() -> None:
    """Half a tick of extra delay at 1 kHz = one tick of delay at 2 kHz with the same RK4 step."""
    params = PlantParams(valve_threshold=0.0, valve_hysteresis=0.0, io_delay_fraction=0.5, **QUIET)
    twice = PlantParams(valve_threshold=0.0, valve_hysteresis=0.0, io_delay_fraction=0.0, **QUIET)
    rng = np.random.default_rng(4)
    u = rng.uniform(-3, 3, (200, 2))
    y0 = equilibrium_state(params)
    one = integrate_ticks(y0, u, params, 1e-3, 4)
    u2 = np.repeat(u, 2, axis=0)  # the same commands held for two 0.5 ms ticks ...
    u2 = np.r_[np.zeros((1, 2)), u2[:-1]]  # ... arriving half a millisecond later
    two = integrate_ticks(y0, u2, twice, 0.5e-3, 2)
    np.testing.assert_allclose(one[:, [Y_X, 6 + Y_X]], two[::2, [Y_X, 6 + Y_X]], rtol=0, atol=1e-12)
    np.testing.assert_allclose(one[:, Y_PA], two[::2, Y_PA], rtol=1e-9)


def test_the_position_reading_is_as_old_as_the_sensor_latency() -> None:
    """Closed loop: the measured position is the true one (recorded at each tick) latency earlier."""
    latency = 0.4e-3
    plant = PlantParams(position_latency_s=latency, position_noise_m=0.0, position_lsb_m=0.0)
    res = simulate(multisine(duration_s=1.0), plant, preset("pid"), seed=1)
    t = res.recording.t_s
    for i in range(2):
        x_true = res.x_true_m[:, i]
        expected = np.interp(t[5:] - latency, t, x_true)  # independent: linear between the ticks
        measured = res.recording.x_m[5:, i]
        assert np.max(np.abs(measured - expected)) < 2e-3 * np.ptp(x_true)
        # and it is really late: the same reading is far from the current position
        assert np.max(np.abs(measured - x_true[5:])) > 10 * np.max(np.abs(measured - expected))


def test_hose_volume_softens_the_oil_column_to_the_compliance_sum() -> None:
    """Pressure kick, valve at null: the oil-column frequency with hoses follows the chamber
    compliance (V / beta + V_hose / beta_hose); without hoses it is the stiffer column."""
    freqs = {}
    for hose in (0.0, 4e-4):
        # (a rigid pan: the closed form is the lumped moving mass on its oil column)
        params = PlantParams(imperfections=False, hose_volume_m3=hose, structural_mode_hz=0.0, **QUIET)
        y0 = equilibrium_state(params)
        y0[Y_PA] += 2e5
        out = integrate_ticks(y0, np.zeros((4000, 2)), params, 1e-4, 1)
        x = out[:, Y_X] - out[:, Y_X].mean()
        spec = np.abs(np.fft.rfft(x * np.hanning(x.size)))
        f = np.fft.rfftfreq(x.size, 1e-4)
        freqs[hose] = f[np.argmax(spec[1:]) + 1]
        assert freqs[hose] == pytest.approx(params.hydraulic_natural_frequency_hz(), rel=0.02)
    # hand calculation of the softening: k = A_A^2 / C_A + A_B^2 / C_B at mid-stroke
    p = PlantParams()
    beta = p.bulk_modulus_pa * p.bulk_modulus_factor
    stiff = []
    for hose in (0.0, 4e-4):
        c_a = (p.dead_volume_m3 + p.chamber_area_a_m2 * 0.0625) / beta + hose / p.hose_bulk_modulus_pa
        c_b = (p.dead_volume_m3 + p.area_b_m2 * 0.0625) / beta + hose / p.hose_bulk_modulus_pa
        stiff.append(p.chamber_area_a_m2**2 / c_a + p.area_b_m2**2 / c_b)
    assert freqs[4e-4] / freqs[0.0] == pytest.approx(np.sqrt(stiff[1] / stiff[0]), rel=0.03)
