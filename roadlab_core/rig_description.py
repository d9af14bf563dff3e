"""What a simulated rig's `plant` may hold: every simulator parameter's name, kind, unit, range, default and source.

This table is the ONE source of the simulated rig's parameters. `rig_worker.plant.params.PlantParams`
takes its field defaults from `PLANT_PARAMETERS[...].default` and refuses exactly what
`plant_problems` refuses; the server validates a sim rig's `plant` (and the plant parameters
among its `imperfections`, see `rig_worker/backends/sim.py`) against it at `POST/PATCH
/api/rigs` with 422 naming the key; `roadlab simulate --plant KEY=VALUE` checks its options with
the same function and messages; `roadlab_core.signal.envelope` derives the reference envelope
(velocity capacity per direction) from the same defaults and overrides. It lives in the pure
core because the server never imports the worker (it runs without the real-time stack).
`tests/roadlab_core/test_rig_description.py` holds PlantParams to it (same names, kinds and
defaults, both ends of every range accepted, whatever PlantParams refuses the server refuses).

Sources (`source` of each entry): [T2] the paper's Table 2, [paper] its text (section 2.4.1),
[DS] a datasheet, [LIT] literature or a simulation tool's default, [EST] an estimate bounded by
published values (tags of `../shared/paper/RIG-DEFAULTS.md`, outside the repository), [num] a numerical choice of the
simulator. Defaults describe a plausible USED lab rig (warm oil, a valve with some null bias), not
a perfect one; docs/simulation.md tables every key and what the default rig reproduces. Ranges
are what a servo-hydraulic road simulator can physically be (generous: a lab may model an unusual
rig, but not a negative mass).
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Literal

Kind = Literal["float", "int", "bool"]

BORE_M = 0.080  # [paper 2.4.1] cylinder bore
ROD_M = 0.056  # [paper 2.4.1] rod diameter
CAP_AREA_M2 = math.pi / 4.0 * BORE_M**2  # 5.027e-3 m^2, piston (cap) side
ANNULUS_AREA_M2 = math.pi / 4.0 * (BORE_M**2 - ROD_M**2)  # 2.564e-3 m^2, rod side (the paper's A)


@dataclass(frozen=True)
class PlantParameter:
    """One parameter: kind, unit, the closed range [low, high] a value must lie in, default, doc, source.

    Quantities that must be positive get a small physical lower bound rather than "> 0": a
    supply pressure of 1e-300 Pa is positive, yet the simulator divides by it.
    """

    kind: Kind
    unit: str = ""
    low: float = 0.0
    high: float = math.inf
    default: float | int | bool = 0.0
    doc: str = ""
    source: str = ""

    def problem(self, value: object) -> str | None:
        """Why `value` is not acceptable, or None."""
        if self.kind == "bool":
            return None if isinstance(value, bool) else f"must be true or false, got {value!r}"
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"must be a number, got {value!r}"
        if self.kind == "int" and not isinstance(value, int):
            return f"must be an integer, got {value!r}"
        if not math.isfinite(value):
            return f"must be finite, got {value!r}"
        if not self.low <= value <= self.high:
            unit = f" {self.unit}" if self.unit else ""
            return f"must be in [{self.low:g}, {self.high:g}]{unit}, got {value!r}"
        return None


def _real(unit: str, low: float, high: float, default: float, doc: str, source: str) -> PlantParameter:
    return PlantParameter("float", unit, low, high, float(default), doc, source)


def _int(unit: str, low: int, high: int, default: int, doc: str, source: str) -> PlantParameter:
    return PlantParameter("int", unit, low, high, int(default), doc, source)


def _bool(default: bool, doc: str, source: str) -> PlantParameter:
    return PlantParameter("bool", "", 0.0, 1.0, bool(default), doc, source)


# response channels of the simulated rig (the bike's accelerometers, computed from the plant),
# in the loop's order: axles = unsprung masses, body = sprung mass at its centre of gravity
# (vertical) and its pitch. Defined here so the server checks a drive-iteration target against them.
RESPONSE_NAMES = ("axle_front_acc", "axle_rear_acc", "body_acc", "body_pitch_acc")
RESPONSE_UNITS = ("m/s^2", "m/s^2", "m/s^2", "rad/s^2")

MAX_DELAY_TICKS = 8  # longest I/O delay the simulated loop keeps [ticks]
PUMP_FLOW_M3_S = 6.0e-4  # default pump flow limit, 36 l/min [m^3/s]: see the pump_flow_m3_s entry

# name -> kind, unit, range, default, doc, source
PLANT_PARAMETERS: dict[str, PlantParameter] = {
    # ---- supply and cylinder ----
    "supply_pressure_pa": _real(
        "Pa", 1e5, 70e6, 210e5, "supply pressure at the valves' P port", "[T2] 210 bar"
    ),
    "tank_pressure_pa": _real(
        "Pa",
        0.0,
        10e6,
        3e5,  # a used rig's return line with filter and cooler
        "return-line (T port) back pressure, gauge",
        "[EST] 3 bar (2-5)",
    ),
    "area_a_m2": _real(
        "m^2",
        1e-6,
        0.1,
        CAP_AREA_M2,
        "cap-side (A) piston area; oil in A extends",
        "[paper 2.4.1] 80 mm bore",
    ),
    "area_b_m2": _real(
        "m^2",
        1e-6,
        0.1,
        ANNULUS_AREA_M2,
        "rod-side (B) annulus area; oil in B retracts",
        "[paper 2.4.1] 80/56 mm annulus (the paper's A = 256.4e-5 m^2)",
    ),
    "double_rod": _bool(
        False,
        "true: a double-rod (symmetric) cylinder, both chambers with area_b_m2 (area_a_m2 is set to it); "
        "false: the paper's single-rod differential cylinder",
        "[paper 2.4.1] single-rod 80/56 mm (the controllers' law is re-derived for it: docs/simulation.md)",
    ),
    "stroke_m": _real("m", 1e-3, 2.0, 0.125, "cylinder stroke", "[paper 2.4.1] 125 mm"),
    "dead_volume_m3": _real(
        "m^3",
        1e-7,
        0.1,
        1.0e-4,
        "oil volume per side between valve and piston at zero stroke (manifold)",
        "[EST] 0.1 l (0.05-0.2)",
    ),
    "hose_volume_m3": _real(
        "m^3",
        0.0,
        0.01,
        0.2e-3,
        "hose volume per side between valve manifold and cylinder port",
        "[LIT/EST] 0.2 l (0-0.5)",
    ),
    "hose_bulk_modulus_pa": _real(
        "Pa",
        1e7,
        1e10,
        0.5e9,
        "effective bulk modulus of the hose section (oil and hose wall)",
        "[LIT/EST] 0.5 GPa",
    ),
    "bulk_modulus_pa": _real(
        "Pa",
        1e7,
        1e10,
        1.4e9,
        "nominal (datasheet) oil bulk modulus",
        "[T2] 1.4 GPa pure oil",
    ),
    "bulk_modulus_factor": _real(
        "1",
        0.01,
        10.0,
        1.0,
        "true / nominal effective bulk modulus (0.7 = 1.0 GPa: aerated, warm oil)",
        "[LIT/EST] effective 0.7-1.4 GPa",
    ),
    "internal_leakage_m3_s_pa": _real(
        "m^3/(s Pa)",
        0.0,
        1e-9,
        1.3324e-16,
        "cross-piston leakage coefficient",
        "[T2] C_tl",
    ),
    # ---- servo valve, MOOG D661 class ----
    "valve_rated_flow_m3_s": _real(
        "m^3/s",
        1e-6,
        0.1,
        1.0e-3,
        "rated flow per land at valve_rated_dp_pa, full opening",
        "[DS/EST] 60 l/min",
    ),
    "valve_rated_dp_pa": _real(
        "Pa",
        1e4,
        70e6,
        35e5,
        "pressure drop per land at the rated flow",
        "[DS] 35 bar per land (70 bar valve)",
    ),
    "valve_gain_factor": _real("1", 0.01, 10.0, 1.0, "true / nominal valve flow gain", "[EST]"),
    # the simulator resolves the spool with 4 RK4 sub-steps per 1 ms tick: above ~500 Hz (or a very
    # heavily damped spool) the integration itself goes unstable
    "valve_freq_hz": _real(
        "Hz",
        10.0,
        500.0,
        80.0,
        "true spool natural frequency (small signal)",
        "[LIT/EST] 80 Hz; a given valve 50-100 Hz",
    ),
    "valve_zeta": _real(
        "1",
        0.05,
        1.5,
        0.7,
        "true spool damping ratio",
        "[LIT/EST] 0.7; a given valve 0.5-0.9",
    ),  # with 500 Hz: 2 zeta w h = 2.4 < 2.8, the RK4 limit
    "valve_rate_limit_per_s": _real(
        "1/s",
        1.0,
        1e5,
        1.0 / 6.5e-3,
        "largest spool speed (full opening per second): the large-signal limit",
        "[DS] 0-100 % step in 6.5 ms",
    ),
    "valve_null_leakage_m3_s": _real(
        "m^3/s",
        0.0,
        0.01,
        5.0e-5,
        "P->T leakage at null and supply pressure (laminar lands)",
        "[EST] 3 l/min at 210 bar (1.5-5)",
    ),
    "valve_linear_dp_pa": _real(
        "Pa",
        1.0,
        10e6,
        1.0e5,
        "orifice law regularised (linear) below this drop",
        "[num] 1 bar",
    ),
    "valve_null_bias": _real(
        "1",
        -0.1,
        0.1,
        0.005,
        "signed spool opening at zero command (fraction of full opening): the valve's hydraulic null offset",
        "[EST] 0.5 % (0-2 %) for a used, warm valve",
    ),
    "valve_null_drift": _real(
        "1",
        0.0,
        0.1,
        0.003,
        "amplitude of the null bias's slow drift (oil temperature): bias + drift sin(2 pi t / period)",
        "[EST] thermal null shift < 0.5 % of rated flow (Moog sheet), more with wear",
    ),
    "valve_null_drift_period_s": _real(
        "s",
        1.0,
        1e5,
        300.0,
        "period of the null-bias drift",
        "[EST] minutes (oil warm-up)",
    ),
    "valve_threshold": _real(
        "1",
        0.0,
        0.05,
        0.001,  # the sheet's bound, reached by a used valve
        "input change (fraction of full command) the spool needs before it moves again (stick-slip of the pilot)",
        "[DS] D661 sheet < 0.1 %",
    ),
    "valve_hysteresis": _real(
        "1",
        0.0,
        0.05,
        0.002,
        "width of the input play (fraction of full command): up- and down-going commands differ by this",
        "[EST] 0.2 % (0.05-0.5 %)",
    ),
    # ---- seal friction and end stops ----
    "coulomb_friction_n": _real("N", 0.0, 1e5, 300.0, "Coulomb seal friction", "[LIT/EST] PTFE servo seals"),
    "breakaway_ratio": _real(
        "1",
        1.0,
        10.0,
        1.3,
        "static / Coulomb friction (>= 1)",
        "[EST] x1.3 breakaway",
    ),
    "stribeck_velocity_m_s": _real("m/s", 1e-5, 1.0, 0.01, "Stribeck velocity", "[EST] 10 mm/s"),
    "friction_smoothing_m_s": _real(
        "m/s",
        1e-6,
        1.0,
        3e-3,
        "width of the smoothed Coulomb sign",
        "[num] 3 mm/s",
    ),
    "viscous_friction_n_s_m": _real("N s/m", 0.0, 1e7, 2000.0, "viscous seal friction", "[EST] (1000-5000)"),
    "end_stop_stiffness_n_m": _real(
        "N/m", 0.0, 1e10, 1.0e7, "end-stop stiffness", "[EST] cushioned steel stop"
    ),
    "end_stop_damping_n_s_m": _real("N s/m", 0.0, 1e8, 2.0e4, "end-stop damping", "[EST]"),
    # ---- structure: wheel pan on the rod end ----
    "structural_mode_hz": _real(
        "Hz",
        0.0,
        300.0,
        60.0,
        "natural frequency of the wheel pan (platform_mass_kg) on its rod-end connection, piston held; "
        "0: the pan is rigid on the rod",
        "[EST] 60 Hz (30-100): wheel-pan / reaction-structure mode",
    ),
    "structural_zeta": _real(
        "1", 0.0, 1.0, 0.03, "damping ratio of the wheel-pan mode", "[EST] light (0.02-0.05)"
    ),
    "rod_end_backlash_m": _real(
        "m",
        0.0,
        1e-3,
        10e-6,
        "free play of the rod-end joint between rod and wheel pan (with structural_mode_hz > 0)",
        "[EST] 0-20 um for a used joint",
    ),
    # ---- one hydraulic supply for both valves ----
    "pump_flow_m3_s": _real(
        "m^3/s",
        0.0,
        0.1,
        PUMP_FLOW_M3_S,
        "flow limit of the one pressure-compensated pump feeding both valves through the accumulator; "
        "0: an ideal supply at supply_pressure_pa",
        "[EST] 1.2x the two valves' mean demand, 30 l/min on the velocity-scaled roads (docs/simulation.md)",
    ),
    "accumulator_volume_m3": _real(
        "m^3", 1e-4, 0.1, 4e-3, "gas volume of the P-line accumulator at pre-charge", "[EST] 4 l"
    ),
    "accumulator_precharge_pa": _real(
        "Pa", 1e5, 70e6, 140e5, "accumulator gas pre-charge pressure", "[EST] 140 bar (2/3 of supply)"
    ),
    # ---- moving parts ----
    "piston_mass_kg": _real("kg", 0.01, 1000.0, 4.0, "piston and rod", "[T2] 4 kg"),
    "platform_mass_kg": _real("kg", 0.0, 1000.0, 10.0, "wheel pan and adapter on the rod", "[EST] 10 kg"),
    # ---- sensors and I/O ----
    "position_noise_m": _real("m", 0.0, 0.01, 0.5e-6, "position sensor noise, rms", "[DS/EST] 0.5 LSB"),
    "position_lsb_m": _real("m", 0.0, 0.01, 1e-6, "position sensor resolution", "[DS] 1 um SSI"),
    "pressure_noise_pa": _real(
        "Pa",
        0.0,
        10e6,
        0.2e5,
        "pressure transducer noise, rms",
        "[EST] inside the +/-0.63 bar accuracy band",
    ),
    "pressure_lsb_pa": _real(
        "Pa",
        0.0,
        10e6,
        250e5 / 32768,
        "pressure input resolution",
        "[DS] 250 bar FS on 16 bit",
    ),
    "pressure_tau_s": _real("s", 0.0, 1.0, 0.7e-3, "pressure transducer first-order lag", "[DS/EST] 0.7 ms"),
    "output_lsb_v": _real(
        "V", 0.0, 1.0, 20.0 / 65536, "analog output resolution", "[DS] 16 bit over +/-10 V"
    ),
    "output_max_v": _real("V", 0.1, 100.0, 10.0, "valve command range +/-", "[DS] +/-10 V"),
    "io_delay_ticks": _int(
        "loop ticks",
        0,
        MAX_DELAY_TICKS,
        1,
        "whole loop ticks between reading the sensors and the valve seeing u",
        "[EST] one sample",
    ),
    "io_delay_fraction": _real(
        "loop ticks",
        0.0,
        0.99,
        0.5,  # 1.5 ms in all with io_delay_ticks = 1
        "fractional part of the I/O delay: the valve sees u (io_delay_ticks + this) ticks after the sensors were read",
        "[EST] 1.5 ms in all (1-2 ms): not a whole number of ticks",
    ),
    "position_latency_s": _real(
        "s",
        0.0,
        2e-3,
        0.3e-3,
        "age of the position reading when the loop samples it (SSI frame); at most 8 ticks",
        "[EST] 0.1-0.5 ms",
    ),
    "imperfections": _bool(
        True,
        "false: ideal sensors (no noise, quantisation or latency), ideal valve (no null bias, threshold or "
        "hysteresis), no friction",
        "[num]",
    ),
    # ---- motorcycle, Honda Monkey 125 class, no rider, pitch plane ----
    # the lightest bike outweighs the heaviest two unsprung masses, so the sprung mass (bike minus
    # unsprung) stays positive whichever of the three a rig sets
    "bike_mass_kg": _real("kg", 60.0, 1000.0, 104.0, "curb mass of the motorcycle", "[DS] Honda Monkey 125"),
    "front_weight_share": _real("1", 0.05, 0.95, 0.47, "front wheel's share of the weight", "[EST] 47 %"),
    "wheelbase_m": _real("m", 0.1, 5.0, 1.145, "wheelbase", "[DS] 1.145 m"),
    "sprung_pitch_inertia_kg_m2": _real("kg m^2", 0.01, 1000.0, 8.0, "sprung pitch inertia", "[EST] (6-11)"),
    "unsprung_front_kg": _real("kg", 0.5, 25.0, 8.0, "front unsprung mass", "[EST] (7-9)"),
    "unsprung_rear_kg": _real("kg", 0.5, 25.0, 12.0, "rear unsprung mass", "[EST] (11-14)"),
    "suspension_front_n_m": _real("N/m", 1.0, 1e7, 6.0e3, "front wheel rate", "[EST] (5-8 kN/m)"),
    "suspension_rear_n_m": _real("N/m", 1.0, 1e7, 15.0e3, "rear wheel rate", "[EST] (12-22 kN/m)"),
    "suspension_front_n_s_m": _real("N s/m", 0.0, 1e6, 600.0, "front suspension damping", "[EST]"),
    "suspension_rear_n_s_m": _real("N s/m", 0.0, 1e6, 1000.0, "rear suspension damping", "[EST]"),
    "tyre_front_n_m": _real("N/m", 1.0, 1e8, 110e3, "front tyre vertical stiffness", "[EST] (90-150 kN/m)"),
    "tyre_rear_n_m": _real("N/m", 1.0, 1e8, 130e3, "rear tyre vertical stiffness", "[EST] (90-150 kN/m)"),
    "tyre_damping_n_s_m": _real("N s/m", 0.0, 1e6, 100.0, "tyre damping", "[EST]"),
    "with_bike": _bool(True, "false: the actuators without the motorcycle", "[num]"),
}

DEFAULTS: dict[str, float | int | bool] = {name: p.default for name, p in PLANT_PARAMETERS.items()}

# What a lab cannot know about its own rig without identifying it: for these keys a datasheet (and
# so a controller's design) states the catalogue value below, whatever the true rig's is. Every
# other key (geometry, masses, supply, the bike, the sensors' specifications) the lab knows.
DATASHEET_VALUES: dict[str, float | int | bool] = {
    "bulk_modulus_factor": 1.0,
    "valve_gain_factor": 1.0,
    "valve_freq_hz": 80.0,  # D661 class sheet: the typical curve, not this valve's
    "valve_zeta": 0.7,
    "valve_null_bias": 0.0,  # nulled when delivered
    "valve_null_drift": 0.0,
    "io_delay_ticks": 1,
    "io_delay_fraction": 0.0,  # the loop is configured for whole ticks
    "position_latency_s": 0.0,
}


def datasheet_plant(plant: dict[str, object]) -> dict[str, object]:
    """The plant dict a lab's datasheet gives for a rig whose true plant is `plant`: known keys kept,
    the DATASHEET_VALUES keys at their catalogue values."""
    return {**plant, **DATASHEET_VALUES}


def plant_problems(plant: dict[str, object], *, where: str = "plant", only_known: bool = False) -> list[str]:
    """Every problem of a `plant` dict, each naming its key; [] when the simulator accepts it.

    only_known: check the plant parameters among other options (a rig's `imperfections` may
    set any of them) and leave the other keys alone.
    """
    problems = []
    for key, value in plant.items():
        spec = PLANT_PARAMETERS.get(key)
        if spec is None:
            if not only_known:
                close = difflib.get_close_matches(key, PLANT_PARAMETERS, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                problems.append(f"{where}.{key[:100]}: unknown plant parameter{hint}")
            continue
        problem = spec.problem(value)
        if problem:
            problems.append(f"{where}.{key}: {problem}")
    return problems


def parse_plant_assignment(text: str, *, where: str = "plant") -> tuple[str, float | int | bool]:
    """`KEY=VALUE` (as `roadlab simulate --plant` takes it) -> (key, typed value).

    The value is read by the key's kind (true/false for bool) and checked like the API checks a
    rig's `plant`; raises ValueError with the same message `plant_problems` gives, naming the key.
    """
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not sep or not key:
        raise ValueError(f"{where}: expected KEY=VALUE, got {text[:100]!r}")
    spec = PLANT_PARAMETERS.get(key)
    if spec is None:
        (problem,) = plant_problems({key: raw}, where=where)
        raise ValueError(problem)
    value: object = raw
    if spec.kind == "bool":
        value = {"true": True, "false": False}.get(raw.lower(), raw)
    else:
        for parse in (int, float) if spec.kind == "int" else (float,):
            try:
                value = parse(raw)
                break
            except ValueError:
                continue
    problems = plant_problems({key: value}, where=where)
    if problems:
        raise ValueError(problems[0])
    return key, value  # type: ignore[return-value]
