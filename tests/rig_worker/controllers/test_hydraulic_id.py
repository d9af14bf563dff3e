"""Batch hydraulic identification: valve dynamics, I/O delay and f1, f3 from simulated closed-loop records."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from scipy import signal

from rig_worker.controllers import layout as L
from rig_worker.controllers.datasheet import RigDatasheet
from rig_worker.controllers.hydraulic_id import identify_hydraulics
from rig_worker.controllers.spec import spec_from_dict
from rig_worker.plant.params import PlantParams
from rig_worker.sim.session import simulate
from tests.rig_worker.rigs import old_adaptive, old_rig
from tests.rig_worker.sim.refs import multisine

ADAPTIVE = old_adaptive()  # tuned for the double-rod rig these identification tests run on

PLANT = old_rig()  # the simulated rig, true valve = the datasheet's unless replaced
DATASHEET = RigDatasheet()  # 80 Hz, zeta 0.7, 1 tick: what the lab knows
# the simulated plant's nominal() keeps its true valve: the controller is told the datasheet's
DATASHEET_VALVE = {"valve_model_freq_hz": 80.0, "valve_model_zeta": 0.7, "valve_model_delay_ticks": 1}
TRUE_VALVES = {
    "65 Hz": {"valve_freq_hz": 65.0},
    "95 Hz, zeta 0.85": {"valve_freq_hz": 95.0, "valve_zeta": 0.85},
    "zeta 0.55": {"valve_zeta": 0.55},
    "2 ticks delay": {"io_delay_ticks": 2},
}


def _record(valve: dict[str, Any], seed: int = 3, duration_s: float = 4.0) -> tuple[PlantParams, Any]:
    plant = replace(PLANT, **valve).with_factors(0.7, 1.2)
    # the default preset: its identifier monitors and does not feed the law, so the record does not depend on it
    res = simulate(multisine(duration_s=duration_s), plant, ADAPTIVE.with_gains(**DATASHEET_VALVE), seed=seed)
    assert res.status == "completed"
    return plant, res.recording


def _identify(rec: Any, **kwargs: Any) -> Any:
    return identify_hydraulics(rec.x_m, rec.p_a_pa, rec.p_b_pa, rec.u_v, 1e-3, DATASHEET, **kwargs)


def _oracle_residual(rec: Any, freq_hz: float, zeta: float, delay: int, start: int = 1000) -> np.ndarray:
    """(2,) rms residual of the regression by brute force: scipy's cont2discrete and a full lstsq per actuator."""
    lam, tau, ps = 2 * np.pi * 40.0, DATASHEET.pressure_tau_s, DATASHEET.supply_pressure_pa
    h_den = np.polymul([1, lam], [1, lam])
    hg_den = np.polymul(h_den, [tau, 1])
    w = 2 * np.pi * freq_hz

    def filt(num: list[float], den: Any, x: np.ndarray, method: str = "bilinear") -> np.ndarray:
        b, a, _ = signal.cont2discrete((num, den), 1e-3, method=method)
        return signal.lfilter(np.ravel(b), a, x, axis=0)

    held = np.vstack([np.zeros((delay, 2)), rec.u_v[: rec.u_v.shape[0] - delay]])
    spool = filt([w * w], [1, 2 * zeta * w, w * w], held, method="zoh")
    pl = rec.p_a_pa - rec.p_b_pa
    q = np.sqrt(np.maximum(np.where(spool >= 0, ps - pl, ps + pl), 0.01 * ps)) * spool
    y = filt([lam * lam, 0], h_den, pl)
    cols = (filt([lam * lam, 0], hg_den, rec.x_m), filt([lam * lam], h_den, pl), filt([lam * lam], hg_den, q))
    out = np.empty(2)
    for i in range(2):
        a = np.column_stack([c[start:, i] for c in cols])
        _, res, *_ = np.linalg.lstsq(a, y[start:, i], rcond=None)
        out[i] = np.sqrt(res[0] / a.shape[0])
    return out


@pytest.fixture(scope="module")
def identified() -> dict[str, tuple[PlantParams, Any, Any]]:
    out = {}
    for name, valve in TRUE_VALVES.items():
        plant, rec = _record(valve)
        out[name] = (plant, rec, _identify(rec))
    return out


@pytest.mark.parametrize("case", list(TRUE_VALVES))
def test_identifies_the_true_valve_and_coefficients(identified: dict[str, Any], case: str) -> None:
    plant, _, ident = identified[case]
    np.testing.assert_allclose(ident.valve_freq_hz, plant.valve_freq_hz, rtol=0.05)
    np.testing.assert_allclose(ident.valve_zeta, plant.valve_zeta, rtol=0.10)
    np.testing.assert_array_equal(ident.io_delay_ticks, [plant.io_delay_ticks] * 2)
    truth = plant.true_over_nominal()
    np.testing.assert_allclose(ident.theta[:, [0, 2]], np.tile(truth[[0, 2]], (2, 1)), rtol=0.05)
    # the datasheet valve model is far off on these rigs: the fit above is not the nominal one by chance
    assert np.all(np.abs(ident.nominal_theta[:, 0] / truth[0] - 1.0) > 0.2)
    assert np.all(ident.nominal_residual_rms > 1.5 * ident.residual_rms)
    assert np.all(ident.r2 > 0.95) and not np.any(ident.valve_at_search_bound)


@pytest.mark.parametrize("case", ["65 Hz", "2 ticks delay"])
def test_residuals_match_a_brute_force_regression(identified: dict[str, Any], case: str) -> None:
    """Variable projection's residual = a full least squares; and the identified model is its local minimum."""
    _, rec, ident = identified[case]
    nominal = _oracle_residual(rec, DATASHEET.valve_freq_hz, DATASHEET.valve_zeta, DATASHEET.io_delay_ticks)
    np.testing.assert_allclose(ident.nominal_residual_rms, nominal, rtol=1e-6)
    for i in range(2):
        f, z, d = ident.valve_freq_hz[i], ident.valve_zeta[i], int(ident.io_delay_ticks[i])
        at_best = _oracle_residual(rec, f, z, d)[i]
        assert at_best == pytest.approx(ident.residual_rms[i], rel=1e-6)
        for nf, nz, nd in (
            (f * 1.03, z, d),
            (f / 1.03, z, d),
            (f, z + 0.04, d),
            (f, z - 0.04, d),
            (f, z, d + 1),
        ):
            assert _oracle_residual(rec, nf, nz, nd)[i] > at_best


def test_datasheet_rig_is_identified_as_the_datasheet() -> None:
    plant, rec = _record({}, seed=6)
    ident = _identify(rec)
    np.testing.assert_allclose(ident.valve_freq_hz, 80.0, rtol=0.03)
    np.testing.assert_allclose(ident.valve_zeta, 0.7, rtol=0.05)
    np.testing.assert_array_equal(ident.io_delay_ticks, [1, 1])
    np.testing.assert_allclose(ident.theta[:, [0, 2]], ident.nominal_theta[:, [0, 2]], rtol=0.02)
    np.testing.assert_allclose(ident.residual_rms, ident.nominal_residual_rms, rtol=0.05)


@pytest.mark.parametrize("case", ["65 Hz", "2 ticks delay"])
def test_warm_start_with_the_identified_valve_fixes_the_online_identifier(
    identified: dict[str, Any], case: str
) -> None:
    """The on-line identifier told the datasheet valve is far off; told the identified one, it is not."""
    plant, rec, ident = identified[case]
    truth = plant.true_over_nominal()
    cold = rec.theta[-1]  # the identified record is a run of the datasheet-told identifier
    assert np.all(np.abs(cold[:, 0] / truth[0] - 1.0) > 0.3)
    warm = simulate(multisine(duration_s=4.0), plant, ADAPTIVE.with_gains(**ident.valve_model()), seed=4)
    assert warm.status == "completed"
    np.testing.assert_allclose(warm.theta_final[:, [0, 2]], np.tile(truth[[0, 2]], (2, 1)), rtol=0.05)


def test_valve_model_gains_reach_the_identifier_and_round_trip() -> None:
    spec = ADAPTIVE.with_gains(valve_model_freq_hz=65.0, valve_model_zeta=0.55, valve_model_delay_ticks=2)
    _, params, _ = spec.build(DATASHEET, 1e-3)
    _, default, _ = ADAPTIVE.build(
        replace(DATASHEET, valve_freq_hz=65.0, valve_zeta=0.55, io_delay_ticks=2), 1e-3
    )
    spool = slice(L.ID_F_SPOOL, L.ID_F_SPOOL + L.ID_FILT_SIZE)
    np.testing.assert_array_equal(params[:, spool], default[:, spool])
    assert params[0, L.ID_DELAY] == 2.0
    assert spec_from_dict(spec.to_dict()) == spec
    for bad in ({"valve_model_freq_hz": -1.0}, {"valve_model_zeta": 0.0}, {"valve_model_delay_ticks": 9}):
        with pytest.raises(ValueError, match="valve_model"):
            ADAPTIVE.with_gains(**bad)


def _good_inputs(n: int = 3000) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    return {k: rng.normal(size=(n, 2)) for k in ("x_m", "p_a_pa", "p_b_pa", "u_v")}


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"u_v": np.zeros((2999, 2))}, "same shape"),
        ({"x_m": np.zeros((3000, 3))}, "x_m must have shape"),
        ({"p_a_pa": np.zeros(3000)}, "p_a_pa must have shape"),
        (
            {
                "x_m": np.zeros((1400, 2)),
                "p_a_pa": np.zeros((1400, 2)),
                "p_b_pa": np.zeros((1400, 2)),
                "u_v": np.zeros((1400, 2)),
            },
            "too short",
        ),  # fmt: skip
    ],
)
def test_bad_shapes_and_lengths_are_refused(change: dict[str, np.ndarray], needle: str) -> None:
    inputs = _good_inputs() | change
    with pytest.raises(ValueError, match=needle):
        identify_hydraulics(**inputs, dt_s=1e-3, nominal=DATASHEET)


@pytest.mark.parametrize("channel", ["x_m", "p_b_pa", "u_v"])
def test_non_finite_samples_are_refused_naming_channel_and_tick(channel: str) -> None:
    inputs = _good_inputs()
    inputs[channel][1234, 1] = np.nan
    with pytest.raises(ValueError, match=f"{channel} has non-finite samples .first at tick 1234, actuator 1"):
        identify_hydraulics(**inputs, dt_s=1e-3, nominal=DATASHEET)


def test_bad_options_and_a_still_rig_are_refused() -> None:
    with pytest.raises(ValueError, match="dt_s"):
        identify_hydraulics(**_good_inputs(), dt_s=0.0, nominal=DATASHEET)
    with pytest.raises(ValueError, match="bandwidth_hz"):
        identify_hydraulics(**_good_inputs(), dt_s=1e-3, nominal=DATASHEET, bandwidth_hz=600.0)
    with pytest.raises(ValueError, match="skip_s"):
        identify_hydraulics(**_good_inputs(), dt_s=1e-3, nominal=DATASHEET, skip_s=-1.0)
    still = {k: np.full((3000, 2), 1.0) for k in ("x_m", "p_a_pa", "p_b_pa", "u_v")}
    with pytest.raises(ValueError, match="does not excite"):
        identify_hydraulics(**still, dt_s=1e-3, nominal=DATASHEET)
