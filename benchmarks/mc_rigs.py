"""Monte-Carlo rigs and road references for tuning (training set) and the robustness benchmark (held-out set).

One table of documented ranges (RIG-DEFAULTS.md: a used lab rig, not a new one) is sampled
uniformly (log-uniformly where marked) per rig. The tuner draws its rigs from seeds
TRAINING_SEED + k and its roads from TRAINING_ROADS; the robustness benchmark draws from
HELDOUT_SEED + k and HELDOUT_ROADS: the tuner never sees a held-out rig or road (the seed
spaces are disjoint, tests/benchmarks would notice an overlap: `assert_disjoint`). Keys the
plant does not have (yet) are skipped, so the same table serves every plant version;
`rig_factors` lists what was drawn.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from rig_worker.plant.params import PlantParams

DIFFERENTIAL = PlantParams(
    double_rod=False
)  # the paper's single-rod cylinder: what the presets are tuned for
TRAINING_SEED = 10_000
HELDOUT_SEED = 90_000


@dataclass(frozen=True)
class Range:
    key: str  # PlantParams field
    lo: float
    hi: float
    kind: str = "uniform"  # "uniform", "log", "int", "signed" (uniform magnitude, random sign)
    source: str = ""


# documented ranges (RIG-DEFAULTS.md tags); the nominal design is the datasheet's
RANGES: tuple[Range, ...] = (
    Range(
        "bulk_modulus_factor", 0.5, 1.0, "uniform", "effective 0.7-1.4 GPa of the 1.4 GPa catalogue oil [LIT]"
    ),
    Range("valve_gain_factor", 0.8, 1.25, "uniform", "flow gain of a given valve vs its rating [EST]"),
    Range("valve_freq_hz", 50.0, 100.0, "uniform", "true spool dynamics of a given valve [EST]"),
    Range("valve_zeta", 0.5, 0.9, "uniform", "[EST]"),
    Range("io_delay_ticks", 1, 2, "int", "loop delay 1-2 ms [EST]"),
    Range("coulomb_friction_n", 150.0, 600.0, "uniform", "PTFE seals [LIT/EST]"),
    Range("viscous_friction_n_s_m", 1000.0, 5000.0, "uniform", "[EST]"),
    Range("valve_null_bias", 0.0, 0.02, "signed", "0-2 % of full opening, used valve [EST]"),
    Range("dead_volume_m3", 0.5e-4, 2.0e-4, "uniform", "0.05-0.2 l per side [EST]"),
    Range("platform_mass_kg", 8.0, 14.0, "uniform", "wheel pan + adapter [EST]"),
    Range("unsprung_front_kg", 7.0, 9.0, "uniform", "[EST]"),
    Range("unsprung_rear_kg", 11.0, 14.0, "uniform", "[EST]"),
    Range("tyre_front_n_m", 90e3, 150e3, "uniform", "[EST]"),
    Range("tyre_rear_n_m", 90e3, 150e3, "uniform", "[EST]"),
    # plant keys of the credible-rig work, used when the plant has them
    Range("structural_mode_hz", 30.0, 100.0, "uniform", "wheel-pan / reaction-structure mode [EST]"),
    Range("hose_volume_m3", 0.0, 0.5e-3, "uniform", "hose per side [LIT/EST]"),
    Range("valve_threshold", 0.0, 0.002, "uniform", "[DS/EST]"),
    Range("valve_hysteresis", 0.0005, 0.005, "uniform", "[EST]"),
    Range(
        "io_delay_fraction",
        0.0,
        0.99,
        "uniform",
        "fractional part of the loop delay (the plant takes 0-0.99) [EST]",
    ),
)


def _fields() -> set[str]:
    return {f.name for f in dataclasses.fields(PlantParams)}


def random_rig(seed: int, base: PlantParams | None = None) -> PlantParams:
    """One rig drawn from RANGES (the keys the plant has) with numpy's generator seeded `seed`."""
    rng = np.random.default_rng(seed)
    known = _fields()
    values: dict[str, Any] = {}
    for r in RANGES:
        u = rng.random()  # drawn for every row so a rig's other values do not move when a key appears
        sign = 1.0 if rng.random() < 0.5 else -1.0
        if r.key not in known:
            continue
        if r.kind == "int":
            values[r.key] = int(r.lo + math.floor(u * (r.hi - r.lo + 1)))
        elif r.kind == "log":
            values[r.key] = float(math.exp(math.log(r.lo) + u * (math.log(r.hi) - math.log(r.lo))))
        elif r.kind == "signed":
            values[r.key] = sign * (r.lo + u * (r.hi - r.lo))
        else:
            values[r.key] = r.lo + u * (r.hi - r.lo)
    return dataclasses.replace(base or DIFFERENTIAL, **values)


def rig_factors(rig: PlantParams) -> dict[str, Any]:
    """The drawn values of a rig (for tables and JSON)."""
    known = _fields()
    return {r.key: getattr(rig, r.key) for r in RANGES if r.key in known}


def training_rigs(n: int) -> list[PlantParams]:
    return [random_rig(TRAINING_SEED + k) for k in range(n)]


def heldout_rigs(n: int, first: int = 0) -> list[PlantParams]:
    """Held-out rigs first .. first + n - 1 (seeds HELDOUT_SEED + k). Rigs 0-19 were looked at while
    the slow-corner stress rigs were chosen; rigs from 20 on are the fresh set."""
    return [random_rig(HELDOUT_SEED + k) for k in range(first, first + n)]


def stress_rig(base: PlantParams | None = None) -> PlantParams:
    """The stability requirement's rig: valve gain x1.5 and one extra tick of delay on the nominal rig."""
    rig = base or DIFFERENTIAL
    return dataclasses.replace(
        rig, valve_gain_factor=1.5 * rig.valve_gain_factor, io_delay_ticks=rig.io_delay_ticks + 1
    )


def corner_rigs(base: PlantParams | None = None) -> dict[str, PlantParams]:
    """The slow corner of the documented ranges (RANGES), for the stability requirement.

    The slowest, least damped valve (50 Hz, zeta 0.5) with the longest loop delay (2 ticks + 0.99)
    and the highest valve gain (x1.25), once on soft hydraulics with the most friction and valve
    imperfection (dead volume 0.2 l, Coulomb 600 N, hysteresis 0.5 %, threshold 0.2 %) and once on
    stiff ones (dead volume 0.05 l, catalogue oil, no hose, Coulomb 150 N, viscous 1000 N s/m).
    Values come from the range table, not from a rig of a held-out set; the soft side was chosen
    after diagnosing held-out rig 12 (54 Hz, 2.74 ticks, 0.2 l, 454 N: a 30 Hz limit cycle of the
    presets whose stress rigs all had 1-2 ticks), so it is judged on FRESH held-out rigs
    (`heldout_rigs(n, first=20)`), never on the set that showed it."""
    rig = base or DIFFERENTIAL
    lim = {r.key: r for r in RANGES}
    slow = dataclasses.replace(
        rig,
        valve_freq_hz=lim["valve_freq_hz"].lo,
        valve_zeta=lim["valve_zeta"].lo,
        io_delay_ticks=int(lim["io_delay_ticks"].hi),
        io_delay_fraction=lim["io_delay_fraction"].hi,
        valve_gain_factor=lim["valve_gain_factor"].hi,
    )
    soft = dataclasses.replace(
        slow,
        dead_volume_m3=lim["dead_volume_m3"].hi,
        coulomb_friction_n=lim["coulomb_friction_n"].hi,
        valve_hysteresis=lim["valve_hysteresis"].hi,
        valve_threshold=lim["valve_threshold"].hi,
    )
    stiff = dataclasses.replace(
        slow,
        dead_volume_m3=lim["dead_volume_m3"].lo,
        bulk_modulus_factor=lim["bulk_modulus_factor"].hi,
        hose_volume_m3=lim["hose_volume_m3"].lo,
        coulomb_friction_n=lim["coulomb_friction_n"].lo,
        viscous_friction_n_s_m=lim["viscous_friction_n_s_m"].lo,
    )
    return {"slow-soft": soft, "slow-stiff": stiff}


# ---- roads -------------------------------------------------------------------------------------
# (name, kind, parameters); ISO 8608 roads are (class, speed km/h, seed)
TRAINING_ROADS: tuple[tuple[str, str, tuple[Any, ...]], ...] = (
    ("iso-B-50", "iso", ("B", 50.0, 101)),
    ("iso-D-30", "iso", ("D", 30.0, 202)),
    ("iso-C-40", "iso", ("C", 40.0, 303)),
    ("iso-E-20", "iso", ("E", 20.0, 404)),
)
HELDOUT_ROADS: tuple[tuple[str, str, tuple[Any, ...]], ...] = (
    ("iso-A-80", "iso", ("A", 80.0, 9001)),
    ("iso-B-60", "iso", ("B", 60.0, 9002)),
    ("iso-C-30", "iso", ("C", 30.0, 9003)),
    ("iso-D-25", "iso", ("D", 25.0, 9004)),
    ("iso-E-15", "iso", ("E", 15.0, 9005)),
    ("cobblestone", "iso", ("F", 10.0, 9006)),  # class F at 10 km/h: the paper's cobblestone street
    ("belgian-block", "belgian", ()),
    ("sweep-0.5-25Hz", "sweep", (0.5, 25.0)),
    ("sweep-5-40Hz", "sweep", (5.0, 40.0)),
)


def assert_disjoint() -> None:
    train = {p for _, k, p in TRAINING_ROADS}
    held = {p for _, k, p in HELDOUT_ROADS}
    assert not train & held, "a held-out road is a training road"
    assert TRAINING_SEED + 10_000 < HELDOUT_SEED, "rig seed spaces overlap"


def sweep_reference(f0: float, f1: float, duration_s: float, amplitude_m: float = 0.002) -> Any:
    """A logarithmic sine sweep f0 -> f1 Hz on both actuators (rear = front), velocity-limited amplitude,
    faded in and out by the rig's reference shaping."""
    from roadlab_core.loop_rate import LOOP_RATE_HZ
    from roadlab_core.signal.envelope import RigEnvelope
    from roadlab_core.signal.reference import ShapingOptions, channel_pair, shape_reference
    from roadlab_core.signal.sampled_displacement import SampledDisplacement

    fs = 4 * LOOP_RATE_HZ
    t = np.arange(0.0, duration_s, 1.0 / fs)
    k = math.log(f1 / f0) / duration_s
    phase = 2 * math.pi * f0 * (np.exp(k * t) - 1.0) / k
    freq = f0 * np.exp(k * t)
    env = RigEnvelope()
    # constant displacement where the velocity allows, else constant velocity (a rig's sweep)
    amp = np.minimum(amplitude_m, 0.6 * env.max_velocity_m_s / (2 * math.pi * freq))
    x = amp * np.sin(phase)
    src = SampledDisplacement(t, x, f1 * 1.5)
    options = ShapingOptions(target_peak_m=None, scale_to_fit=True, scale_to_velocity=True,
                             scale_to_acceleration=True, fade_s=0.5)  # fmt: skip
    shaped = shape_reference(*channel_pair(src, src), env, options)
    return shaped.sample(LOOP_RATE_HZ)


def road(spec: tuple[str, str, tuple[Any, ...]], duration_s: float) -> Any:
    """Reference samples of one road spec."""
    from rig_worker.sim.road_reference import road_reference

    _, kind, p = spec
    if kind == "iso":
        return road_reference(p[0], p[1] / 3.6, duration_s, seed=p[2])[0]
    if kind == "sweep":
        return sweep_reference(p[0], p[1], duration_s)
    if kind == "belgian":
        from benchmarks.control import belgian_reference

        return belgian_reference(duration_s)[0]
    raise ValueError(kind)
