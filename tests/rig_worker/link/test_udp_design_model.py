"""The udp backend's design model: the cylinder the rig record describes, as the simulated backend derives it from its plant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rig_worker.backends.udp import datasheet_of
from rig_worker.plant.params import PlantParams
from rig_worker.sim.design import datasheet_for
from roadlab_core.rig_description import DEFAULTS


@pytest.mark.parametrize("double_rod", [False, True])
def test_the_geometry_gives_the_design_model_the_simulated_backend_gives_the_same_cylinder(
    double_rod: bool,
) -> None:
    # the oracle: the simulated backend's design model of a plant with this cylinder (rig_worker.sim.design)
    sim = datasheet_for(PlantParams(double_rod=double_rod))
    udp = datasheet_of(
        {"geometry": {"piston_diameter_m": 0.080, "rod_diameter_m": 0.056, "double_rod": double_rod}}
    )
    assert udp.area_a_m2 == pytest.approx(sim.area_a_m2, rel=1e-9)
    assert udp.area_b_m2 == pytest.approx(sim.area_b_m2, rel=1e-9)
    np.testing.assert_allclose(udp.hydraulic_coefficients(), sim.hydraulic_coefficients(), rtol=1e-9)
    np.testing.assert_allclose(udp.valve_weights(), sim.valve_weights(), rtol=1e-9)


def test_a_differential_cylinder_has_the_full_bore_on_side_a() -> None:
    ds = datasheet_of({"geometry": {"piston_diameter_m": 0.1, "rod_diameter_m": 0.05, "double_rod": False}})
    assert ds.area_a_m2 == pytest.approx(math.pi / 4 * 0.1**2, rel=1e-12)
    assert ds.area_b_m2 == pytest.approx(math.pi / 4 * (0.1**2 - 0.05**2), rel=1e-12)
    assert ds.area_ratio == pytest.approx(4.0 / 3.0, rel=1e-12)


def test_a_rig_record_without_geometry_is_the_default_plant_the_emulator_plays() -> None:
    udp, sim = datasheet_of({}), datasheet_for(PlantParams())
    assert bool(DEFAULTS["double_rod"]) == (udp.area_ratio == 1.0)
    assert (udp.area_a_m2, udp.area_b_m2, udp.stroke_m) == pytest.approx(
        (sim.area_a_m2, sim.area_b_m2, sim.stroke_m)
    )


def test_an_impossible_cylinder_is_refused() -> None:
    with pytest.raises(ValueError, match="rod diameter"):
        datasheet_of({"geometry": {"piston_diameter_m": 0.05, "rod_diameter_m": 0.06}})
