"""Controllers and identifiers are built from the design model (a RigDatasheet), never from the simulator's truth."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import numpy as np
import pytest

import rig_worker.controllers as controllers_pkg
from rig_worker.controllers.datasheet import RigDatasheet
from rig_worker.controllers.presets import PRESETS
from rig_worker.plant.params import PlantParams
from rig_worker.sim.design import datasheet_for
from rig_worker.sim.session import SimulatedRigSession
from tests.rig_worker.sim.refs import multisine

PKG = Path(controllers_pkg.__file__).resolve().parent


def _imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


@pytest.mark.parametrize("path", sorted(PKG.glob("*.py")), ids=lambda p: p.name)
def test_no_controller_module_imports_the_simulated_plant(path: Path) -> None:
    bad = {
        m
        for m in _imported_modules(path)
        if m == "rig_worker.plant"
        or m.startswith(("rig_worker.plant.", "rig_worker.sim", "rig_worker.backends"))
    }
    assert not bad, f"{path.name} imports {sorted(bad)}: controllers may only see a RigDatasheet"


def test_build_refuses_the_plant_itself() -> None:
    for spec in PRESETS.values():
        with pytest.raises(TypeError, match="RigDatasheet"):
            spec.build(PlantParams(), 1e-3)  # type: ignore[arg-type]


def test_the_true_rig_does_not_reach_the_controller() -> None:
    """Two simulated rigs that differ only in what a lab cannot know (oil, valve gain and dynamics,
    delay) give the controller bit-identical parameters; what a lab knows (geometry) does change them."""
    plain = PlantParams()
    worn = dataclasses.replace(
        PlantParams(), valve_freq_hz=55.0, valve_zeta=0.5, io_delay_ticks=2
    ).with_factors(0.6, 1.4)
    # the catalogue values, with the drawing's cylinder (the differential 80/56 mm one by default)
    expected = dataclasses.replace(
        RigDatasheet(),
        area_a_m2=plain.area_a_m2,
        area_b_m2=plain.area_b_m2,
        tank_pressure_pa=plain.tank_pressure_pa,
    )  # (the lab knows its return line's back pressure: a gauge reading)
    assert datasheet_for(worn) == datasheet_for(plain) == expected
    ref = multisine(duration_s=0.2)
    for name, spec in PRESETS.items():
        a = SimulatedRigSession(ref, plain, spec)
        b = SimulatedRigSession(ref, worn, spec)
        np.testing.assert_array_equal(a._cparams, b._cparams, err_msg=name)
    bigger = dataclasses.replace(PlantParams(), supply_pressure_pa=180e5)
    assert datasheet_for(bigger).supply_pressure_pa == 180e5


def test_recorded_truth_is_relative_to_the_design_model() -> None:
    from rig_worker.controllers.presets import ADAPTIVE
    from rig_worker.sim.session import simulate

    res = simulate(multisine(duration_s=0.3), PlantParams().with_factors(0.7, 1.2), ADAPTIVE, seed=1)
    np.testing.assert_allclose(res.recording.theta_true[0], [0.7, 0.7, 0.84], rtol=1e-12)
