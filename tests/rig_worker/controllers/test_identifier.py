"""On-line identifier of f1, f2, f3: its filters, its valve model, and what it converges to on the simulated rig."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from rig_worker.controllers import layout as L
from rig_worker.controllers.datasheet import RigDatasheet
from rig_worker.controllers.identifier import _df2t
from rig_worker.controllers.presets import ADAPTIVE_IDENTIFIED
from rig_worker.controllers.spec import ControllerSpec
from rig_worker.plant.model import Y_XV
from rig_worker.plant.params import PlantParams
from rig_worker.sim.session import SimulatedRigSession, simulate
from tests.rig_worker.rigs import old_adaptive, old_rig
from tests.rig_worker.sim.refs import multisine

ADAPTIVE = old_adaptive()  # tuned for the double-rod rig these identifier tests run on

MISMATCHED = old_rig().with_factors(0.7, 1.2)


def _identifier_params() -> np.ndarray:
    _, params, _ = ADAPTIVE.build(RigDatasheet(), 1e-3)
    return params[0]


def _run_filter(p: np.ndarray, offset: int, x: np.ndarray) -> np.ndarray:
    s = np.zeros(L.CS_SIZE)
    return np.array([_df2t(p, offset, s, L.IDS_Z, v) for v in x])


@pytest.mark.parametrize(
    ("offset", "num", "with_sensor_lag"),
    [(L.ID_F_DPL, "s", False), (L.ID_F_PL, "1", False), (L.ID_F_DX, "s", True), (L.ID_F_Q, "1", True)],
)
def test_regression_filters_match_scipy(offset: int, num: str, with_sensor_lag: bool) -> None:
    """Each packed filter is the bilinear discretisation of (s) lam^2/(s+lam)^2 (x 1/(tau s + 1))."""
    p = _identifier_params()
    nominal = RigDatasheet()
    lam = 2 * np.pi * ADAPTIVE.backstepping.identifier_hz
    den = np.polymul([1, lam], [1, lam])
    if with_sensor_lag:
        den = np.polymul(den, [nominal.pressure_tau_s, 1])
    numerator = [lam * lam, 0.0] if num == "s" else [lam * lam]
    b, a, _ = signal.cont2discrete((numerator, den), 1e-3, method="bilinear")
    x = np.random.default_rng(1).normal(size=400)
    np.testing.assert_allclose(
        _run_filter(p, offset, x), signal.lfilter(np.ravel(b), a, x), rtol=1e-9, atol=1e-9
    )


def test_filtered_derivative_has_the_analytic_gain_at_low_frequency() -> None:
    """s H(s) at 3 Hz: amplitude w |H(jw)| of a sine, i.e. the filter differentiates what it passes."""
    p = _identifier_params()
    lam = 2 * np.pi * ADAPTIVE.backstepping.identifier_hz
    w = 2 * np.pi * 3.0
    t = np.arange(4000) * 1e-3
    y = _run_filter(p, L.ID_F_DPL, np.sin(w * t))[2000:]
    expected = w * lam**2 / (w**2 + lam**2)
    assert np.max(np.abs(y)) == pytest.approx(expected, rel=2e-3)


def test_modelled_spool_follows_the_simulated_valve() -> None:
    """The identifier's nominal spool model (ZOH, I/O delay) against the plant's integrated spool state."""
    ref = multisine(duration_s=1.5, amplitude_m=0.002)
    session = SimulatedRigSession(ref, old_rig(), ADAPTIVE, seed=2)
    model, plant_spool = [], []
    for _ in range(1400):
        session.advance(1)
        model.append(session._cstate[:, L.IDS_SPOOL].copy())
        # the controller saw the state at the start of the tick; the session has since integrated it
        plant_spool.append(session.state_vector[[Y_XV, 6 + Y_XV]] * 10.0)
    model_v, plant_v = np.array(model)[300:], np.array(plant_spool)[299:-1]
    assert np.sqrt(np.mean((model_v - plant_v) ** 2)) < 0.01 * np.sqrt(np.mean(plant_v**2))


def _batch_least_squares(rec: object, p: np.ndarray, start: int) -> np.ndarray:
    """The same regression solved at once with scipy filters: an independent implementation of the RLS target."""
    nominal = RigDatasheet()
    lam = 2 * np.pi * ADAPTIVE.backstepping.identifier_hz
    h_den = np.polymul([1, lam], [1, lam])
    hg_den = np.polymul(h_den, [nominal.pressure_tau_s, 1])
    w, z = 2 * np.pi * nominal.valve_freq_hz, nominal.valve_zeta

    def filt(num: list[float], den: np.ndarray, x: np.ndarray, method: str = "bilinear") -> np.ndarray:
        b, a, _ = signal.cont2discrete((num, den), 1e-3, method=method)
        return signal.lfilter(np.ravel(b), a, x, axis=0)

    applied = np.vstack([np.zeros((1, 2)), rec.u_v[:-1]])  # one tick of I/O delay
    spool = filt([w * w], np.array([1, 2 * z * w, w * w]), applied, method="zoh")
    pl = rec.p_a_pa - rec.p_b_pa
    ps = nominal.supply_pressure_pa
    q = np.sqrt(np.maximum(np.where(spool >= 0, ps - pl, ps + pl), 0.01 * ps)) * spool
    y = filt([lam * lam, 0], h_den, pl)
    cols = (filt([lam * lam, 0], hg_den, rec.x_m), filt([lam * lam], h_den, pl), filt([lam * lam], hg_den, q))
    fn = p[L.BS_F1N : L.BS_F1N + 3]
    out = np.empty((2, 3))
    for i in range(2):
        a = np.column_stack([c[start:, i] * fn[j] for j, c in enumerate(cols)])
        out[i] = np.linalg.lstsq(a, y[start:, i], rcond=None)[0]
    return out


@pytest.mark.parametrize("rig", [MISMATCHED, old_rig()], ids=["mismatched", "nominal"])
def test_estimates_converge_to_the_true_stiffness_and_valve_gain(rig: PlantParams) -> None:
    res = simulate(multisine(duration_s=6.0), rig, ADAPTIVE, seed=4)
    assert res.status == "completed"
    final = res.theta_final
    truth = res.recording.theta_true
    np.testing.assert_allclose(final[:, [0, 2]], truth[:, [0, 2]], rtol=0.05)
    batch = _batch_least_squares(res.recording, _identifier_params(), start=500)
    np.testing.assert_allclose(final[:, [0, 2]], batch[:, [0, 2]], rtol=0.03)


def test_no_update_without_excitation() -> None:
    """Holding still (valve near null, where its flow is leakage), the estimates stay where they started."""
    ref = multisine(duration_s=3.0, amplitude_m=0.0)
    spec: ControllerSpec = ADAPTIVE.with_gains(theta_initial=(0.8, 1.0, 0.9))
    session = SimulatedRigSession(ref, MISMATCHED, spec, seed=5)
    session.advance(3000)
    assert session.status == "completed"
    assert np.all(session._cstate[:, L.IDS_TICKS] == 3000)  # it ran every tick ...
    np.testing.assert_allclose(session.recording().theta[-1], [[0.8, 1.0, 0.9]] * 2, atol=1e-12)  # ... gated
    ungated = simulate(ref, MISMATCHED, spec.with_gains(identifier_min_velocity_m_s=0.0), seed=5)
    assert not np.allclose(ungated.theta_final, [[0.8, 1.0, 0.9]] * 2)  # what the gate holds back


def test_a_zero_initial_estimate_is_kept() -> None:
    """theta_initial f2 = 0 (no leakage, a legal warm start) must not be mistaken for 'uninitialised'."""
    spec = ADAPTIVE.with_gains(identifier=False, gamma=(0.0, 0.0, 0.0), theta_initial=(0.8, 0.0, 0.9))
    res = simulate(multisine(duration_s=0.5), old_rig(), spec, seed=1)
    np.testing.assert_array_equal(res.law_theta_final, [[0.8, 0.0, 0.9]] * 2)


def test_the_law_stays_inside_the_bounds_when_the_valve_model_is_wrong() -> None:
    """A 60 Hz valve modelled as 80 Hz drives the fed identifier to its bounds; theta x c stays projected."""

    rig = old_rig(valve_freq_hz=60.0).with_factors(0.7, 1.2)
    spec = ADAPTIVE_IDENTIFIED.with_gains(valve_model_freq_hz=80.0)
    session = SimulatedRigSession(multisine(duration_s=6.0), rig, spec, seed=2)
    lo = session._cparams[0, L.BS_LO : L.BS_LO + 3]
    hi = session._cparams[0, L.BS_HI : L.BS_HI + 3]
    while not session.finished:
        session.advance(200)
        law = session.law_theta()
        assert np.all(law >= lo - 1e-12) and np.all(law <= hi + 1e-12)


def test_a_monitoring_identifier_leaves_the_law_untouched() -> None:
    """Preset `adaptive`: the identifier only estimates; commands are bit-identical to the law without it."""
    ref = multisine(duration_s=2.0)
    with_id = simulate(ref, MISMATCHED, ADAPTIVE, seed=6)
    without = simulate(ref, MISMATCHED, ADAPTIVE.with_gains(identifier=False), seed=6)
    np.testing.assert_array_equal(with_id.recording.u_v, without.recording.u_v)
    np.testing.assert_array_equal(with_id.law_theta_final, without.theta_final)
    assert not np.array_equal(with_id.theta_final, without.theta_final)  # but it did estimate


def test_a_feeding_identifier_drives_the_law() -> None:
    """Preset `adaptive-identified`: the law uses theta x its tracking corrections, theta converges."""
    res = simulate(multisine(duration_s=6.0), MISMATCHED, ADAPTIVE_IDENTIFIED, seed=4)
    assert res.status == "completed"
    truth = res.recording.theta_true
    np.testing.assert_allclose(res.theta_final[:, [0, 2]], truth[:, [0, 2]], rtol=0.05)
    # the corrections stay near 1 (tiny tuned gains), so the law runs on nearly the physical values
    np.testing.assert_allclose(res.law_theta_final[:, [0, 2]], truth[:, [0, 2]], rtol=0.1)
