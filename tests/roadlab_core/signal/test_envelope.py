"""The reference envelope is the simulated plant's own capacity: the same valve, supply, areas and loads.

Oracles: a root solve of the two orifice laws and the force balance (independent of the closed
form in Hydraulics), the simulated plant's steady speed with the valve fully open, and the server's
limits for a sim rig against `roadlab simulate`'s envelope for the same plant.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from rig_worker.plant.model import Y_V, equilibrium_state, integrate_ticks
from rig_worker.plant.params import PlantParams
from roadlab_core.cli import main
from roadlab_core.signal.envelope import Hydraulics, RigEnvelope, envelope_for_plant
from tests.server.runs.lab import Lab


def _root_speed(h: Hydraulics, extending: bool, load_n: float) -> float:
    """Solve the lands and the force balance for v numerically: p_A, p_B from Q = K sqrt(dp) per land."""
    kv, aa, ab, ps, pt = (
        h.valve_coefficient,
        h.area_a_m2,
        h.area_b_m2,
        h.supply_pressure_pa,
        h.tank_pressure_pa,
    )

    def net_force(v: float) -> float:
        if extending:  # P -> A (meter-in), B -> T (meter-out)
            pa, pb = ps - (aa * v / kv) ** 2, pt + (ab * v / kv) ** 2
            return aa * pa - ab * pb - load_n - h.coulomb_friction_n - h.viscous_friction_n_s_m * v
        pa, pb = pt + (aa * v / kv) ** 2, ps - (ab * v / kv) ** 2  # P -> B, A -> T
        return -(aa * pa - ab * pb - load_n) - h.coulomb_friction_n - h.viscous_friction_n_s_m * v

    return float(brentq(net_force, 0.0, 5.0, xtol=1e-14))


@pytest.mark.parametrize(
    "plant", [{}, {"double_rod": True}, {"supply_pressure_pa": 150e5, "tank_pressure_pa": 5e5}]
)
def test_velocity_capacity_per_direction_solves_the_lands_and_the_force_balance(plant: dict) -> None:
    h = Hydraulics.from_plant(plant)
    for load in h.static_loads_n:
        for extending in (True, False):
            assert h.full_open_velocity_m_s(extending, load) == pytest.approx(
                _root_speed(h, extending, load), rel=1e-9
            )
    assert h.max_velocity_m_s == pytest.approx(0.75 * min(h.extend_velocity_m_s, h.retract_velocity_m_s))


def test_the_defaults_are_the_default_plants() -> None:
    assert Hydraulics() == Hydraulics.from_plant({})
    assert RigEnvelope() == envelope_for_plant({})


def test_the_differential_cylinder_retracts_slower_than_it_extends() -> None:
    diff, sym = Hydraulics.from_plant({"double_rod": False}), Hydraulics.from_plant({"double_rod": True})
    assert diff.retract_velocity_m_s < diff.extend_velocity_m_s
    # unloaded, frictionless: v_ext / v_ret = sqrt(A_A / A_B)
    bare = Hydraulics(
        static_loads_n=(0.0, 0.0), coulomb_friction_n=0.0, viscous_friction_n_s_m=0.0, tank_pressure_pa=0.0
    )
    assert bare.extend_velocity_m_s / bare.retract_velocity_m_s == pytest.approx(
        math.sqrt(bare.area_a_m2 / bare.area_b_m2), rel=1e-12
    )
    assert sym.extend_velocity_m_s == pytest.approx(
        sym.retract_velocity_m_s, rel=0.02
    )  # only the load differs


@pytest.mark.parametrize("double_rod", [False, True])
@pytest.mark.parametrize("command_v", [10.0, -10.0])
def test_the_simulated_plant_reaches_the_envelopes_full_open_speed(
    command_v: float, double_rod: bool
) -> None:
    """Open loop, valve fully open, no bike: the plant's steady speed is Hydraulics' full-open speed
    (friction on; the laminar null-leakage paths the model keeps open add about 1 %). The envelope is
    the valves' capacity at supply pressure: on an ideal supply here; the default 36 l/min pump holds
    it only while the accumulator lasts (two valves fully open draw about 200 l/min)."""
    plant = {
        "with_bike": False,
        "valve_null_leakage_m3_s": 0.0,
        "double_rod": double_rod,
        "pump_flow_m3_s": 0.0,
        "structural_mode_hz": 0.0,  # a rigid pan: its lightly damped mode would ring in the speed
    }
    params = PlantParams(**plant, valve_null_bias=0.0, valve_null_drift=0.0)
    h = Hydraulics.from_plant(plant)
    start = 0.01 if command_v > 0 else 0.115
    out = integrate_ticks(
        equilibrium_state(params, (start, start)), np.full((60, 2), command_v), params, 1e-3, 4
    )
    expected = h.full_open_velocity_m_s(command_v > 0, h.static_loads_n[0])
    assert abs(out[-1, Y_V]) == pytest.approx(expected, rel=0.01)


def test_simulate_and_the_server_shape_to_the_same_envelope(client, tmp_path: Path, capsys) -> None:
    plant = {
        "double_rod": False,
        "valve_rated_flow_m3_s": 0.8e-3,
        "supply_pressure_pa": 180e5,
        "bike_mass_kg": 150.0,
    }
    rig = Lab(client).rig("slow-valve", plant=plant)
    expected = envelope_for_plant(plant)
    assert rig["limits"]["max_velocity_m_s"] == pytest.approx(expected.max_velocity_m_s, rel=1e-12)
    assert rig["limits"]["max_acceleration_m_s2"] == pytest.approx(expected.max_acceleration_m_s2, rel=1e-12)
    assert expected.max_velocity_m_s < RigEnvelope().max_velocity_m_s  # a weaker valve, a lower limit
    # an explicit limit is kept
    kept = Lab(client).rig("explicit", plant=plant, limits={"max_velocity_m_s": 0.1})
    assert kept["limits"]["max_velocity_m_s"] == 0.1
    # roadlab simulate with the same plant shapes to the same envelope
    t = np.arange(0, 3.0, 0.002)
    x = 0.003 * np.sin(2 * np.pi * 1.3 * t)
    ref = tmp_path / "r.csv"
    np.savetxt(ref, np.c_[t, x, x], delimiter=",", header="t,x_front,x_rear", comments="")
    args = [a for k, v in plant.items() for a in ("--plant", f"{k}={str(v).lower()}")]
    assert main(["simulate", "--reference", str(ref), "--controller", "pid", "--json", *args]) == 0
    env = json.loads(capsys.readouterr().out)["envelope"]
    assert env["max_velocity_m_s"] == pytest.approx(rig["limits"]["max_velocity_m_s"], rel=1e-12)
    assert env["max_acceleration_m_s2"] == pytest.approx(rig["limits"]["max_acceleration_m_s2"], rel=1e-12)
