"""A sim rig's `plant`: the server's table (roadlab_core/rig_description.py) against the simulator's own
parameters (rig_worker.plant.params.PlantParams, built by rig_worker.backends.sim.plant_from_options),
and the API's 422s naming the key."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from rig_worker.backends.sim import plant_from_options
from rig_worker.plant.params import MAX_DELAY_TICKS, PlantParams
from roadlab_core.rig_description import PLANT_PARAMETERS, plant_problems
from tests.server.runs.lab import Lab

FIELDS = {f.name: f for f in dataclasses.fields(PlantParams)}
DEFAULTS = dataclasses.asdict(PlantParams())


def _kind(value: object) -> str:
    return "bool" if isinstance(value, bool) else "int" if isinstance(value, int) else "float"


def _ends(name: str) -> list[float | int | bool]:
    """The extreme values the table accepts for `name`."""
    spec = PLANT_PARAMETERS[name]
    if spec.kind == "bool":
        return [False, True]
    return [int(spec.low), int(spec.high)] if spec.kind == "int" else [spec.low, spec.high]


def test_the_table_names_exactly_the_simulators_parameters_with_their_kinds() -> None:
    assert set(PLANT_PARAMETERS) == set(FIELDS)
    for name, value in DEFAULTS.items():
        assert PLANT_PARAMETERS[name].kind == _kind(value), name
    assert PLANT_PARAMETERS["io_delay_ticks"].high == MAX_DELAY_TICKS


def test_every_default_lies_inside_its_range() -> None:
    assert plant_problems(DEFAULTS) == []


@pytest.mark.parametrize("name", sorted(PLANT_PARAMETERS))
def test_the_simulator_builds_a_finite_plant_at_both_ends_of_every_range(name: str) -> None:
    for value in _ends(name):
        assert plant_problems({name: value}) == [], (name, value)
        # what the worker does with a rig's plant (a double-rod cylinder overrides area_a_m2)
        extra = {"double_rod": False} if name == "area_a_m2" else {}
        params = plant_from_options({name: value, **extra}, {})
        assert getattr(params, name) == value
        assert np.isfinite(params.to_array()).all(), (name, value)


@pytest.mark.parametrize("name", sorted(PLANT_PARAMETERS))
def test_whatever_the_simulator_refuses_the_server_refuses(name: str) -> None:
    """PlantParams' own checks are the oracle: each value it raises on is a server 422 as well."""
    candidates: list[object] = [0, -1, -1e-9, 1, 1.5, MAX_DELAY_TICKS + 1, math.nan, math.inf, -math.inf, "x"]
    refused_by_both = 0
    for value in candidates:
        try:
            PlantParams(**{name: value})  # type: ignore[arg-type]
        except (ValueError, TypeError):
            assert plant_problems({name: value}), (name, value)
            refused_by_both += 1
    assert refused_by_both >= (0 if PLANT_PARAMETERS[name].kind == "bool" else 2), name  # NaN, inf


def test_problems_name_the_key_and_say_why() -> None:
    (unknown,) = plant_problems({"supply_pressure": 2e7})
    assert unknown == "plant.supply_pressure: unknown plant parameter (did you mean 'supply_pressure_pa'?)"
    (out_of_range,) = plant_problems({"supply_pressure_pa": 1e9})
    assert out_of_range == "plant.supply_pressure_pa: must be in [100000, 7e+07] Pa, got 1000000000.0"
    assert plant_problems({"io_delay_ticks": 1.0}) == ["plant.io_delay_ticks: must be an integer, got 1.0"]
    assert plant_problems({"with_bike": 1}) == ["plant.with_bike: must be true or false, got 1"]
    assert plant_problems({"piston_mass_kg": True}) == ["plant.piston_mass_kg: must be a number, got True"]
    assert plant_problems({"seed": 3, "valve_gain_factor": 0}, where="imperfections", only_known=True) == [
        "imperfections.valve_gain_factor: must be in [0.01, 10] 1, got 0"
    ]


BAD_PLANTS = [
    ({"plant": {"supply_presure_pa": 2e7}}, ("plant.supply_presure_pa", "did you mean")),
    ({"plant": {"bulk_modulus_pa": -1.0}}, ("plant.bulk_modulus_pa: must be in",)),
    ({"plant": {"piston_mass_kg": float("inf")}}, ('"piston_mass_kg"', "finite")),  # the JSON layer's 422
    ({"plant": {"front_weight_share": 1.0}}, ("plant.front_weight_share",)),
    ({"plant": {"io_delay_ticks": 9}}, ("plant.io_delay_ticks",)),
    ({"plant": {"with_bike": "yes"}}, ("plant.with_bike",)),
    ({"imperfections": {"valve_gain_factor": -0.2, "seed": 1}}, ("imperfections.valve_gain_factor",)),
]


def test_bad_plants_are_422_naming_the_key_and_nothing_is_stored(client) -> None:
    for body, needles in BAD_PLANTS:
        text = json.dumps({"name": "bad-plant", **body})  # allows Infinity, as a sloppy client might send
        r = client.post("/api/rigs", content=text, headers={"content-type": "application/json"})
        assert r.status_code == 422, body
        for needle in needles:
            assert needle in r.text, (body, needle)
    assert client.get("/api/rigs").json()["total"] == 0


def test_a_full_plant_round_trips_and_patches_are_checked_too(client) -> None:
    lab = Lab(client)
    rig = lab.rig(
        "full-plant", plant=DEFAULTS, imperfections={"bulk_modulus_factor": 0.7, "fault": "position_nan"}
    )
    assert rig["plant"] == DEFAULTS
    r = client.patch(f"/api/rigs/{rig['id']}", json={"plant": {"stroke_m": 0.0}})
    assert r.status_code == 422 and "plant.stroke_m" in r.text
    assert client.get(f"/api/rigs/{rig['id']}").json()["plant"] == DEFAULTS  # unchanged
    r = client.patch(f"/api/rigs/{rig['id']}", json={"plant": {"stroke_m": 0.2}})
    assert r.status_code == 200 and r.json()["plant"] == {"stroke_m": 0.2}
