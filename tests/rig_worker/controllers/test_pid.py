"""PID + velocity feed-forward step against a hand-computed oracle; integrator holds while saturated."""

from __future__ import annotations

import numpy as np
import pytest

from rig_worker.controllers import layout as L
from rig_worker.controllers.datasheet import RigDatasheet
from rig_worker.controllers.spec import ControllerSpec, PidGains, spec_from_dict
from rig_worker.controllers.step import controller_step


def _build(g: PidGains) -> tuple[int, np.ndarray, np.ndarray]:
    return ControllerSpec("pid", "pid", pid=g).build(RigDatasheet(), 1e-3)


def test_pid_matches_the_textbook_discrete_law() -> None:
    g = PidGains(kp_v_m=1000.0, ki_v_m_s=500.0, kd_v_s_m=2.0, kff_v_s_m=15.0, derivative_cutoff_hz=50.0)
    kind, params, state = _build(g)
    u = np.zeros(2)
    rng = np.random.default_rng(1)
    integ, e_prev, ed = 0.0, None, 0.0
    alpha = 1 - np.exp(-2 * np.pi * 50.0 * 1e-3)
    for _ in range(100):
        ref = np.zeros((2, 4))
        ref[:, 0] = 0.06 + 1e-3 * rng.normal()
        ref[:, 1] = 0.05 * rng.normal()
        meas = np.tile([0.06, 1e7, 1e7], (2, 1))
        controller_step(kind, params, state, ref, meas, u)
        e = ref[0, 0] - 0.06
        e_prev = e if e_prev is None else e_prev
        ed += alpha * ((e - e_prev) / 1e-3 - ed)
        e_prev = e
        integ += e * 1e-3
        expected = np.clip(1000 * e + 500 * integ + 2.0 * ed + 15.0 * ref[0, 1], -10, 10)
        assert u[0] == pytest.approx(expected, abs=1e-12)


def test_integrator_holds_while_saturated() -> None:
    kind, params, state = _build(PidGains(kp_v_m=1e5, ki_v_m_s=1e5, kff_v_s_m=0.0))
    u = np.zeros(2)
    ref = np.tile([0.07, 0.0, 0.0, 0.0], (2, 1))
    meas = np.tile([0.06, 1e7, 1e7], (2, 1))
    for _ in range(100):
        controller_step(kind, params, state, ref, meas, u)
    assert u[0] == 10.0
    assert state[0, L.PIDS_INTEG] == 0.0  # saturated from the first tick: never integrated


def test_spec_round_trips_and_rejects_unknown_gains() -> None:
    spec = ControllerSpec("pid", "pid", pid=PidGains(kp_v_m=123.0))
    assert spec_from_dict(spec.to_dict()) == spec
    with pytest.raises(ValueError):
        spec_from_dict({"kind": "pid", "gains": {"kp": 1.0}})
    with pytest.raises(ValueError):
        spec_from_dict({"kind": "mpc"})
