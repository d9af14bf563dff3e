"""Model-based controllers stay stable on rigs they were not tuned on (the remedies of issue 10).

Closed-loop runs of a few seconds on hand-built hard rigs (not the tuner's training rigs, not the
benchmark's held-out ones): a fast valve and 1 tick of delay with the wheel-pan mode high in its
range, the stability requirement's x1.5 valve gain + one extra tick with the pan mode at both
ends of its range, and a slow valve with nearly 3 ticks of delay on soft hydraulics. The
supervisor's oscillation detector is the judge (a limit cycle ends the run `unstable`). The oracle that the rigs are hard: the same law without its pressure feedback filter
limit-cycles on them (and the gains tuned before the slow corner was a stress rig do on the slow
valve). Plus the filter and the robust adaptation in isolation.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import signal

from rig_worker.controllers import layout as L
from rig_worker.controllers.presets import DEFAULT, PRESETS
from rig_worker.controllers.spec import BacksteppingGains, ControllerSpec, feedback_biquad
from rig_worker.controllers.step import controller_step
from rig_worker.plant.params import PlantParams
from rig_worker.sim.design import datasheet_for
from rig_worker.sim.session import simulate
from tests.rig_worker.sim.refs import multisine

NOMINAL = PlantParams(double_rod=False)
HARD_RIGS = {
    # fast, stiff valve and one tick: the pan mode at 87 Hz sits where the law's loop gain is highest
    "fast-valve-pan-87Hz": dataclasses.replace(
        NOMINAL, valve_freq_hz=97.0, valve_zeta=0.6, io_delay_ticks=1, structural_mode_hz=87.0,
        valve_gain_factor=1.25,
    ),
    "stress-pan-60Hz": dataclasses.replace(NOMINAL, valve_gain_factor=1.5, io_delay_ticks=NOMINAL.io_delay_ticks + 1),
    "stress-pan-100Hz": dataclasses.replace(
        NOMINAL, valve_gain_factor=1.5, io_delay_ticks=NOMINAL.io_delay_ticks + 1, structural_mode_hz=100.0
    ),
    # near the slow corner of the documented ranges (not the tuner's corner rig): a slow, lightly damped
    # valve, nearly 3 ticks of loop delay, high valve gain on soft hydraulics with the most friction
    "slow-valve-3-ticks": dataclasses.replace(
        NOMINAL, valve_freq_hz=51.0, valve_zeta=0.5, io_delay_ticks=2, io_delay_fraction=0.95,
        valve_gain_factor=1.25, dead_volume_m3=2e-4, coulomb_friction_n=600.0, valve_hysteresis=0.005,
        valve_threshold=0.002,
    ),
}  # fmt: skip
# the backstepping preset before its slow-corner stress rigs (tuned on 1-2 ticks only): the oracle that
# "slow-valve-3-ticks" is hard
BACKSTEPPING_BEFORE_CORNER = {"k1_per_s": 548.0, "k2_per_s": 103.0, "k3_per_s": 1480.0, "observer_hz": 21.5,
                              "mass_factor": 4.0, "valve_tau_s": 0.00356, "command_filter_hz": 70.5,
                              "bias_gamma": 0.345, "pressure_filter_hz": 18.6}  # fmt: skip
MODEL_BASED = ("backstepping", "adaptive")


def _run(spec: ControllerSpec, rig: PlantParams) -> tuple[str, list[str], np.ndarray]:
    ref = multisine(duration_s=3.0, amplitude_m=0.004)
    res = simulate(ref, rig, spec, seed=3)
    e = res.recording.ref_x_m - res.recording.x_m
    return res.status, [t["name"] for t in res.trips], np.sqrt(np.mean(e**2, axis=0))


@pytest.mark.parametrize("rig", list(HARD_RIGS))
@pytest.mark.parametrize("name", sorted({*MODEL_BASED, DEFAULT}))
def test_no_limit_cycle_on_an_untuned_hard_rig(name: str, rig: str) -> None:
    status, trips, rmse = _run(PRESETS[name], HARD_RIGS[rig])
    assert status == "completed" and not trips, (status, trips)
    # tracking, not just surviving: measured 0.09-0.27 mm (backstepping), 0.15-0.59 mm (adaptive) on this
    # 4 / 2 / 1.3 mm multisine
    assert np.all(rmse < 0.8e-3), rmse


@pytest.mark.parametrize("rig", ["fast-valve-pan-87Hz", "stress-pan-100Hz"])
@pytest.mark.parametrize("name", MODEL_BASED)
def test_without_its_pressure_filter_the_law_limit_cycles_there(name: str, rig: str) -> None:
    status, trips, _ = _run(PRESETS[name].with_gains(pressure_filter_hz=0.0), HARD_RIGS[rig])
    assert status == "unstable" and "oscillation" in trips


def test_gains_tuned_without_the_slow_corner_limit_cycle_there() -> None:
    spec = PRESETS["backstepping"].with_gains(**BACKSTEPPING_BEFORE_CORNER)
    status, trips, _ = _run(spec, HARD_RIGS["slow-valve-3-ticks"])
    assert status == "unstable" and "oscillation" in trips


def test_the_lowpass_is_the_bilinear_butterworth() -> None:
    b, a = signal.butter(2, 25.0, fs=1000.0)  # bilinear with pre-warping, as RBJ's Q = 1/sqrt(2) low-pass
    c = feedback_biquad("lowpass", 25.0, 1.0 / np.sqrt(2.0), 1e-3)
    np.testing.assert_allclose(c, np.concatenate([b / a[0], a[1:] / a[0]]), rtol=1e-9, atol=1e-12)


def test_the_notch_removes_its_frequency_and_passes_dc() -> None:
    c = feedback_biquad("notch", 60.0, 2.0, 1e-3)
    _, h = signal.freqz(c[:3], np.concatenate([[1.0], c[3:]]), worN=[0.0, 60.0, 20.0, 200.0], fs=1000.0)
    np.testing.assert_allclose(np.abs(h[:2]), [1.0, 0.0], atol=1e-9)
    assert np.all(np.abs(h[2:]) > 0.9)
    np.testing.assert_array_equal(feedback_biquad("lowpass", 0.0, 0.7, 1e-3), 0.0)  # off
    np.testing.assert_array_equal(feedback_biquad("lowpass", 600.0, 0.7, 1e-3), 0.0)  # above Nyquist: off


def test_the_law_sees_the_filtered_pressure() -> None:
    """At rest (e = 0, differentiator velocity 0) z2 = phi2 - x3 follows minus the filtered load pressure:
    scipy's lfilter on the same samples, started at rest on the first one, is the oracle."""
    g = BacksteppingGains(pressure_filter_hz=30.0, observer="diff")
    kind, params, state = ControllerSpec("b", "backstepping", backstepping=g).build(
        datasheet_for(NOMINAL), 1e-3
    )
    c = params[0, L.BS_PF_B0 : L.BS_PF_B0 + 5]
    u = np.zeros(2)
    ref = np.tile([0.0625, 0.0, 0.0, 0.0], (2, 1))
    pa = np.r_[np.full(5, 100e5), np.full(40, 120e5)]
    z2 = []
    for k in range(pa.size):
        controller_step(kind, params, state, ref, np.tile([0.0625, pa[k], 0.0], (2, 1)), u)
        z2.append(state[0, L.BSS_Z2])
    b_, a_ = c[:3], np.r_[1.0, c[3:]]
    filtered, _ = signal.lfilter(b_, a_, pa, zi=signal.lfiltic(b_, a_, [pa[0]] * 2, [pa[0]] * 2))
    np.testing.assert_allclose(z2[0] - np.array(z2), filtered - pa[0], rtol=1e-9, atol=1e-3)
    assert filtered[6] - pa[0] < 0.1 * (pa[6] - pa[0])  # and it is filtered: not the raw step


def test_sigma_leakage_and_rate_bound() -> None:
    """Sigma modification pulls an estimate back to the design model; the rate bound caps each tick's step."""
    g = BacksteppingGains(gamma=(0.0, 0.0, 1e3), theta_sigma_per_s=2.0, theta_rate_max_per_s=0.5,
                          theta_initial=(1.0, 1.0, 0.5), adapt_min_velocity_m_s=1.0)  # fmt: skip
    kind, params, state = ControllerSpec("a", "backstepping", backstepping=g).build(
        datasheet_for(NOMINAL), 1e-3
    )
    u = np.zeros(2)
    ref = np.tile([0.0625, 0.0, 0.0, 0.0], (2, 1))
    meas = np.tile([0.0625, 50e5, 50e5], (2, 1))
    theta = [state[0, L.CS_THETA + 2]]
    for _ in range(
        200
    ):  # no excitation (gate closed): only the leakage acts, d theta = -sigma (theta - 1) dt
        controller_step(kind, params, state, ref, meas, u)
        theta.append(state[0, L.CS_THETA + 2])
    steps = np.diff(theta)
    assert np.all(steps > 0) and np.all(steps <= 0.5e-3 + 1e-15)  # towards 1, at most rate x dt per tick
    assert theta[-1] == pytest.approx(
        0.5 + 200 * 0.5e-3, abs=1e-9
    )  # sigma (1 - 0.5) = 1 > 0.5: the bound holds
