"""Backstepping law: Lyapunov decrease in continuous time, sign(u) branch, projection bounds, fixed vs adaptive."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rig_worker.controllers import layout as L
from rig_worker.controllers.backstepping import _backstepping_law
from rig_worker.controllers.spec import BacksteppingGains, ControllerSpec
from rig_worker.controllers.step import controller_step
from rig_worker.plant.params import PlantParams
from rig_worker.sim.design import datasheet_for
from tests.rig_worker.rigs import old_rig


def _params(gamma: tuple[float, float, float], k: float = 60.0) -> tuple[np.ndarray, PlantParams]:
    plant = old_rig(with_bike=False)
    spec = ControllerSpec(
        "a", "backstepping", backstepping=BacksteppingGains(k1_per_s=k, k2_per_s=k, k3_per_s=k, gamma=gamma)
    )
    _, params, _ = spec.build(datasheet_for(plant), 1e-3)
    return params[0].copy(), plant


def test_lyapunov_function_decreases_along_a_continuous_time_run() -> None:
    """Noise-free, matched model M x'' = A P_L - F, P_L' = f1 v + f2 P_L + f3 sqrt(P_s - sign(u) P_L) u."""
    p, plant = _params((0.5, 0.5, 0.5))
    f = np.array(plant.hydraulic_coefficients())
    fn = p[L.BS_F1N : L.BS_F1N + 3]
    area, mass, ps = p[L.BS_AREA], p[L.BS_MASS], p[L.BS_PS]
    load = mass * 9.81
    gam = p[L.BS_G1 : L.BS_G1 + 3] * fn**2 / ps**2  # Gamma_i in the units of f_i
    w, amp = 2 * np.pi * 3.0, 0.01

    def ref(t: float) -> tuple[float, float, float, float]:
        return (
            amp * np.sin(w * t),
            amp * w * np.cos(w * t),
            -amp * w * w * np.sin(w * t),
            -amp * w**3 * np.cos(w * t),
        )

    def law(t: float, s: np.ndarray) -> tuple:
        r = ref(t)
        # a double-rod rig with p_A + p_B = P_s: s(u) of the law is the paper's sqrt(P_s - sign(u) x3)
        pa, pb = (ps + s[2]) / 2, (ps - s[2]) / 2
        return _backstepping_law(
            r[0], r[1], r[2], r[3], s[0], s[1], s[2], s[1], load, s[3], s[4], s[5], p, pa, pb
        )

    def dyn(t: float, s: np.ndarray) -> list[float]:
        u, e, z1, z2, r1, r2, sq = law(t, s)
        x3_dot = f[0] * s[1] + f[1] * s[2] + f[2] * np.sqrt(ps - np.sign(u) * s[2]) * u
        theta_dot = -(gam / fn) * np.array([r1, r2, sq * u]) * z2
        return [s[1], (area * s[2] - load) / mass, x3_dot, *theta_dot]

    s0 = np.array([0.002, 0.0, load / area, 1.3, 0.5, 0.8])  # start off the reference, estimates wrong
    sol = solve_ivp(dyn, (0, 1.5), s0, method="LSODA", rtol=1e-10, atol=[1e-12, 1e-10, 1e-3, 1e-12, 1e-12, 1e-12],
                    dense_output=True, max_step=5e-4)  # fmt: skip
    assert sol.success
    v = []
    for t in np.linspace(0, 1.5, 1501):
        s = sol.sol(t)
        _, e, z1, z2, *_ = law(t, s)
        f_err = f - s[3:] * fn
        v.append(0.5 * (e * e + z1 * z1 + z2 * z2) + np.sum(f_err**2 / (2 * gam)))
    v = np.array(v)
    assert np.all(np.diff(v) <= 1e-9 * v[0])
    assert v[-1] < 0.9 * v[0]


def test_sign_of_u_is_solved_consistently() -> None:
    p, _ = _params((0.0, 0.0, 0.0))
    rng = np.random.default_rng(3)
    for _ in range(200):
        x3 = rng.uniform(-150e5, 150e5)
        args = rng.normal(size=6) * np.array([0.01, 0.2, 20, 2000, 0.01, 0.2])
        ps = p[L.BS_PS]
        u, *_, sq = _backstepping_law(
            args[0], args[1], args[2], args[3], args[4], args[5], x3, args[5], 500.0, 1, 1, 1, p,
            (ps + x3) / 2, (ps - x3) / 2,
        )  # fmt: skip
        assert sq == pytest.approx(np.sqrt(p[L.BS_PS] - np.sign(u) * x3))


def test_projection_keeps_estimates_bounded_under_bad_excitation() -> None:
    spec = ControllerSpec("a", "backstepping", backstepping=BacksteppingGains(gamma=(1e4, 1e4, 1e4)))
    kind, params, state = spec.build(datasheet_for(old_rig()), 1e-3)
    rng = np.random.default_rng(0)
    u = np.zeros(2)
    lo = params[0, L.BS_LO : L.BS_LO + 3]
    hi = params[0, L.BS_HI : L.BS_HI + 3]
    seen = np.zeros((3000, 2, 3))
    for k in range(3000):
        ref = np.zeros((2, 4))
        ref[:, 0] = 0.0625 + 0.02 * np.sign(np.sin(k / 7.0))  # square waves: nothing persistent about it
        ref[:, 1] = 0.2 * np.sign(np.cos(k / 5.0))
        meas = np.empty((2, 3))
        meas[:, 0] = 0.0625 + 1e-3 * rng.normal(size=2)
        meas[:, 1] = 110e5 + 30e5 * rng.normal(size=2)
        meas[:, 2] = 100e5 + 30e5 * rng.normal(size=2)
        controller_step(kind, params, state, ref, meas, u)
        assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= 10.0)
        seen[k] = state[:, L.CS_THETA : L.CS_THETA + 3]
    assert np.all(seen >= lo - 1e-12) and np.all(seen <= hi + 1e-12)
    assert np.min(seen[:, :, 2]) > 0  # f3 estimate away from zero
    assert np.ptp(seen[:, 0, 0]) > 0  # it did adapt


def test_fixed_backstepping_keeps_nominal_estimates() -> None:
    spec = ControllerSpec("b", "backstepping", backstepping=BacksteppingGains())
    kind, params, state = spec.build(datasheet_for(old_rig()), 1e-3)
    u = np.zeros(2)
    ref = np.tile([0.063, 0.1, 1.0, 10.0], (2, 1))
    meas = np.tile([0.0625, 110e5, 100e5], (2, 1))
    for _ in range(50):
        controller_step(kind, params, state, ref, meas, u)
    np.testing.assert_array_equal(state[:, L.CS_THETA : L.CS_THETA + 3], 1.0)
    assert not spec.adaptive


def test_bounds_must_contain_nominal_and_keep_f3_positive() -> None:
    with pytest.raises(ValueError):
        BacksteppingGains(theta_lo=(0.3, 0.0, 0.0))
    with pytest.raises(ValueError):
        BacksteppingGains(theta_lo=(1.2, 0.0, 0.3))


def test_adaptation_pauses_while_the_reference_rests() -> None:
    """Holding still gives Eq. 16 nothing but sensor noise: without the excitation gate the tuned
    law's f3 estimate drifted to its bound in 3 s on the mismatched rig and the rear limit-cycled."""
    from rig_worker.controllers.presets import ADAPTIVE
    from rig_worker.sim.session import simulate
    from tests.rig_worker.sim.refs import multisine

    rig = old_rig().with_factors(0.7, 1.2)
    hold = multisine(duration_s=4.0, amplitude_m=0.0)
    res = simulate(hold, rig, ADAPTIVE, seed=5)
    assert res.status == "completed"
    np.testing.assert_array_equal(res.law_theta_final, 1.0)
    assert np.sqrt(np.mean(res.recording.u_v**2)) < 0.5
    # the drift the gate prevents, shown with a 100x adaptation gain and the robust adaptation off (with it on,
    # the drift is only a little slower: 0.88 against 0.86 here; the gate is what holds the estimate at rest)
    fast = ADAPTIVE.with_gains(gamma=(0.000132, 0.0, 2.0), adapt_min_velocity_m_s=0.0)
    plain = fast.with_gains(theta_sigma_per_s=0.0, deadzone_pa=0.0, theta_rate_max_per_s=0.0)
    ungated = simulate(hold, rig, plain, seed=5)
    assert np.min(ungated.law_theta_final[:, 2]) < 0.9
