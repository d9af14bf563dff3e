"""The wheel pan on its rod-end joint (structural mode, backlash) and the one shared supply (pump, accumulator).

Oracles: the undamped two-mass eigenproblem (piston on its oil column, pan on the joint spring);
the joint's free play read off the right-hand side; the oil balance of the accumulator's gas law
against the pistons' displaced volume.
"""

from __future__ import annotations

import numpy as np
import pytest

from rig_worker.plant.model import (
    Y_PA,
    Y_PAN,
    Y_SUP,
    Y_V,
    Y_X,
    equilibrium_state,
    integrate_ticks,
    rhs,
)
from rig_worker.plant.params import GAS_EXPONENT, PUMP_BAND_PA, SUPPLY_LINE_COMPLIANCE_M3_PA, PlantParams

DT = 1e-3
SEALED = {  # valve at null passes nothing, no leakage, no friction, no bike: a sealed oil column
    "with_bike": False,
    "imperfections": False,
    "internal_leakage_m3_s_pa": 0.0,
    "valve_null_leakage_m3_s": 0.0,
    "hose_volume_m3": 0.0,
    "pump_flow_m3_s": 0.0,
}


def _oil_stiffness(p: PlantParams) -> float:
    beta = p.bulk_modulus_pa * p.bulk_modulus_factor
    va = p.dead_volume_m3 + p.chamber_area_a_m2 * p.stroke_m / 2
    vb = p.dead_volume_m3 + p.area_b_m2 * p.stroke_m / 2
    return beta * (p.chamber_area_a_m2**2 / va + p.area_b_m2**2 / vb)


def _peaks_hz(signal: np.ndarray, n: int) -> list[float]:
    """The n largest spectral peaks (parabolic interpolation on a Hann-windowed FFT)."""
    x = (signal - signal.mean()) * np.hanning(signal.size)
    mag = np.abs(np.fft.rfft(x, 8 * signal.size))
    df = 1.0 / (DT * 8 * signal.size)
    idx = [i for i in range(1, mag.size - 1) if mag[i] > mag[i - 1] and mag[i] >= mag[i + 1]]
    idx = sorted(idx, key=lambda i: -mag[i])[:n]
    out = []
    for i in idx:
        a, b, c = np.log(mag[i - 1 : i + 2])
        out.append((i + 0.5 * (a - c) / (a - 2 * b + c)) * df)
    return sorted(out)


@pytest.mark.parametrize("mode_hz", [30.0, 60.0, 100.0])
def test_pan_mode_frequencies_are_the_two_mass_eigenfrequencies(mode_hz: float) -> None:
    p = PlantParams(**SEALED, structural_mode_hz=mode_hz, structural_zeta=0.0, rod_end_backlash_m=0.0)
    y0 = equilibrium_state(p)
    y0[Y_PAN] += 0.3 * y0[Y_PAN]  # release 30 % of the joint's static compression: stays in contact
    out = integrate_ticks(y0, np.zeros((4000, 2)), p, DT, 8)
    mp, mpan, k = p.piston_mass_kg, p.platform_mass_kg, p.pan_stiffness_n_m
    assert k == pytest.approx(mpan * (2 * np.pi * mode_hz) ** 2)
    # absolute coordinates (piston, pan): M q'' + K q = 0
    stiff = np.array([[_oil_stiffness(p) + k, -k], [-k, k]])
    w2 = np.linalg.eigvals(np.linalg.solve(np.diag([mp, mpan]), stiff))
    expected = sorted(np.sqrt(np.real(w2)) / (2 * np.pi))
    # the pan's absolute motion is dominated by the lower (pan) mode; the upper one (the piston on
    # its oil column, 700+ Hz) lies beyond the 1 kHz sampling's Nyquist rate
    (got,) = _peaks_hz(out[:, Y_X] + out[:, Y_PAN], 1)
    assert got == pytest.approx(expected[0], rel=5e-3)
    assert expected[0] < mode_hz  # the piston is not held: the oil column softens the pan mode
    # the front pan only was released: the rear stays at rest
    assert np.ptp(out[:, 6 + Y_X]) < 1e-12 and np.ptp(out[:, Y_PAN + 1]) < 1e-12


def test_the_joint_passes_no_force_inside_its_free_play() -> None:
    gap = 20e-6
    # the play is an imperfection (imperfections=false removes it): on, with friction off
    free = {**SEALED, "imperfections": True, "coulomb_friction_n": 0.0, "viscous_friction_n_s_m": 0.0}
    p = PlantParams(**free, structural_mode_hz=60.0, rod_end_backlash_m=gap)
    y = equilibrium_state(p)
    g = 9.81
    for e, force_on_pan in ((0.5 * gap, 0.0), (gap, 0.0), (-10e-6, p.pan_stiffness_n_m * 10e-6)):
        y[Y_PAN], y[Y_PAN + 2] = e, 0.0
        dy = rhs(y, np.zeros(2), p)
        pan_acc = dy[Y_V] + dy[Y_PAN + 2]  # absolute acceleration of the pan
        assert pan_acc == pytest.approx(force_on_pan / p.platform_mass_kg - g, rel=1e-9, abs=1e-9)
    # beyond the play in tension the joint pulls the pan down
    y[Y_PAN] = gap + 5e-6
    dy = rhs(y, np.zeros(2), p)
    assert dy[Y_V] + dy[Y_PAN + 2] == pytest.approx(-p.pan_stiffness_n_m * 5e-6 / p.platform_mass_kg - g)
    # the static state: the joint carries the pan's weight in compression, the tyre sees the rod's x
    y0 = equilibrium_state(p)
    assert y0[Y_PAN] == pytest.approx(-p.platform_mass_kg * g / p.pan_stiffness_n_m)
    np.testing.assert_allclose(rhs(y0, np.zeros(2), p)[[Y_V, Y_PAN + 2]], 0.0, atol=1e-6)


def test_a_rigid_pan_is_the_lumped_moving_mass() -> None:
    rigid = PlantParams(**SEALED, structural_mode_hz=0.0)
    y = equilibrium_state(rigid)
    y[Y_PA] += 1e5  # one bar more on the cap side
    dy = rhs(y, np.zeros(2), rigid)
    assert dy[Y_V] == pytest.approx(1e5 * rigid.chamber_area_a_m2 / rigid.moving_mass_kg, rel=1e-6)
    assert dy[Y_PAN] == dy[Y_PAN + 2] == 0.0


def _gas_volume(p: PlantParams, ps: np.ndarray) -> np.ndarray:
    return p.accumulator_volume_m3 * (p.accumulator_precharge_pa / ps) ** (1.0 / GAS_EXPONENT)


def test_the_shared_supply_droops_by_the_accumulators_oil_balance() -> None:
    # both pistons extend from 20 mm on a fixed opening; the pump gives at most 2e-4 m^3/s
    p = PlantParams(**{**SEALED, "pump_flow_m3_s": 2e-4}, structural_mode_hz=0.0)
    y0 = equilibrium_state(p, (0.02, 0.02))
    assert y0[Y_SUP] == pytest.approx(p.supply_pressure_pa)  # no leakage: the setting itself
    n = 300
    out = integrate_ticks(y0, np.full((n, 2), 4.0), p, DT, 4)
    ps = out[:, Y_SUP]
    assert ps[-1] < p.supply_pressure_pa - 10e5  # simultaneous demand droops the supply
    pump = np.clip((p.supply_pressure_pa - ps) * p.pump_flow_m3_s / PUMP_BAND_PA, 0.0, p.pump_flow_m3_s)
    pumped = np.sum(0.5 * (pump[1:] + pump[:-1])) * DT
    beta = p.bulk_modulus_pa
    drawn = 0.0
    for o in (0, 6):  # oil into the cap sides: displaced volume + compression of the chamber's oil
        va = p.dead_volume_m3 + p.chamber_area_a_m2 * out[:, o + Y_X]
        drawn += p.chamber_area_a_m2 * (out[-1, o + Y_X] - out[0, o + Y_X])
        drawn += np.sum(0.5 * (va[1:] + va[:-1]) / beta * np.diff(out[:, o + Y_PA]))
    released = _gas_volume(p, ps[-1]) - _gas_volume(p, ps[0])
    released += SUPPLY_LINE_COMPLIANCE_M3_PA * (ps[0] - ps[-1])
    assert released + pumped == pytest.approx(drawn, rel=0.02)


def test_an_ideal_supply_keeps_its_pressure() -> None:
    p = PlantParams(**SEALED, structural_mode_hz=0.0)  # pump_flow_m3_s = 0
    out = integrate_ticks(equilibrium_state(p, (0.02, 0.02)), np.full((100, 2), 4.0), p, DT, 4)
    assert np.all(out[:, Y_SUP] == p.supply_pressure_pa)
