"""The design model of a simulated rig: the datasheet a lab running that rig would have.

`datasheet_for(plant)` copies what a lab knows about its rig (geometry from the drawings, the
supply pressure it set, masses it weighed, the motorcycle's data, its sensors' and valve's
catalogue ratings) and takes the CATALOGUE values (`RigDatasheet` defaults) for what it cannot
know: the oil's actual bulk modulus (warm, aerated: `bulk_modulus_factor`), the valve's actual
flow gain (`valve_gain_factor`), its actual spool dynamics, its actual I/O delay. The controller
is built from this, never from `plant` itself (SimulatedRigSession).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from rig_worker.controllers.datasheet import RigDatasheet
from rig_worker.plant.params import PlantParams

# PlantParams fields a lab knows (measured, drawn, set, or the catalogue rating of the part)
_KNOWN = (
    "supply_pressure_pa",
    "tank_pressure_pa",
    "area_a_m2",
    "area_b_m2",
    "stroke_m",
    "dead_volume_m3",
    "bulk_modulus_pa",  # the oil catalogue's value; the simulated truth is x bulk_modulus_factor
    "internal_leakage_m3_s_pa",
    "valve_rated_flow_m3_s",  # the valve's rating; the truth is x valve_gain_factor
    "valve_rated_dp_pa",
    "valve_null_leakage_m3_s",
    "pressure_tau_s",
    "output_max_v",
    "piston_mass_kg",
    "platform_mass_kg",
    "with_bike",
    "unsprung_front_kg",
    "unsprung_rear_kg",
)


def datasheet_for(plant: PlantParams, base: RigDatasheet | None = None) -> RigDatasheet:
    """The datasheet of the simulated rig `plant`: its known fields over `base` (catalogue defaults)."""
    known = {k: getattr(plant, k) for k in _KNOWN if hasattr(plant, k)}
    # a double-rod rig's chamber A has the annulus (PlantParams.chamber_area_a_m2 where it has one)
    known["area_a_m2"] = getattr(plant, "chamber_area_a_m2", plant.area_a_m2)
    return replace(base or RigDatasheet(), **known)


def true_over_design(plant: PlantParams, datasheet: RigDatasheet) -> NDArray[np.float64]:
    """(3,) the simulated rig's f1, f2, f3 divided by the design model's (the truth of theta).

    Both by the design model's definition (RigDatasheet.hydraulic_coefficients), the truth with
    the simulated rig's own oil (x bulk_modulus_factor) and valve flow gain (x valve_gain_factor)."""
    truth = replace(
        datasheet_for(plant, datasheet),
        bulk_modulus_pa=plant.bulk_modulus_pa * plant.bulk_modulus_factor,
        valve_rated_flow_m3_s=plant.valve_rated_flow_m3_s * plant.valve_gain_factor,
    )
    return np.asarray(truth.hydraulic_coefficients()) / np.asarray(datasheet.hydraulic_coefficients())
