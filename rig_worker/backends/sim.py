"""The simulated-rig backend: `rig_worker.sim.SimulatedRigSession` behind the `RigBackend` interface, plus sensor faults.

Each run gets its own copy of the plant, built from the rig record: `plant` holds true
parameters (fields of `rig_worker.plant.params.PlantParams`), `imperfections` holds the
true-vs-nominal factors (`bulk_modulus_factor`, `valve_gain_factor`), the noise `seed`, and
optionally one injected sensor fault for commissioning and safety tests:

    fault          "position_nan" | "pressure_nan" | "position_out_of_range" | "pressure_out_of_range"
                   | "position_stuck"
    fault_actuator "front" | "rear" (or 0 | 1)
    fault_t_s      onset [s of reference time] (default 1.0)

Faults act on the sensor, as a broken transducer would: from the onset the reading of that
actuator is NaN, far out of range, or frozen at its last value while the piston moves.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rig_worker.backends.base import RigBackend, RigSession, RunSpec
from rig_worker.controllers.presets import preset
from rig_worker.controllers.spec import ControllerSpec
from rig_worker.plant.model import Y_PA, Y_PB, Y_X
from rig_worker.plant.params import PlantParams
from rig_worker.safety.preflight import Readiness
from rig_worker.sim.session import SimulatedRigSession
from roadlab_core.loop_rate import LOOP_RATE_HZ
from roadlab_core.wire.reference_samples import ReferenceSamples
from roadlab_core.wire.run_recording import RunRecording

FAULTS = ("position_nan", "pressure_nan", "position_out_of_range", "pressure_out_of_range", "position_stuck")
_IMPERFECTION_KEYS = (
    "bulk_modulus_factor",
    "valve_gain_factor",
    "seed",
    "fault",
    "fault_actuator",
    "fault_t_s",
)


@dataclasses.dataclass(frozen=True)
class SensorFault:
    kind: str
    actuator: int
    t_s: float

    @classmethod
    def from_options(cls, options: dict[str, Any]) -> SensorFault | None:
        kind = options.get("fault")
        if kind in (None, "", "none"):
            return None
        if kind not in FAULTS:
            raise ValueError(f"unknown sensor fault {kind!r}; one of {', '.join(FAULTS)}")
        act = options.get("fault_actuator", "front")
        actuator = {"front": 0, "rear": 1, 0: 0, 1: 1}.get(act)
        if actuator is None:
            raise ValueError(f"fault_actuator must be front or rear, got {act!r}")
        t_s = float(options.get("fault_t_s", 1.0))
        if not math.isfinite(t_s) or t_s < 0:
            raise ValueError("fault_t_s must be a finite time >= 0 [s]")
        return cls(str(kind), actuator, t_s)


def plant_from_options(plant: dict[str, Any] | None, imperfections: dict[str, Any] | None) -> PlantParams:
    """PlantParams from the rig's `plant` (fields) and `imperfections` (factors); ValueError on unknown keys."""
    known = {f.name for f in dataclasses.fields(PlantParams)}
    values = dict(plant or {})
    imp = dict(imperfections or {})
    for key in ("bulk_modulus_factor", "valve_gain_factor"):
        if key in imp:
            values[key] = float(imp[key])
    unknown = set(values) - known
    if unknown:
        raise ValueError(f"unknown plant parameters: {', '.join(sorted(unknown))}")
    unknown_imp = set(imp) - set(_IMPERFECTION_KEYS) - known
    if unknown_imp:
        raise ValueError(f"unknown imperfections: {', '.join(sorted(unknown_imp))}")
    for key in set(imp) & known - {"bulk_modulus_factor", "valve_gain_factor"}:
        values[key] = imp[key]
    return PlantParams(**values)


def controller_from_claim(kind: str, gains: dict[str, Any]) -> ControllerSpec:
    """ControllerSpec for the server's controller choice (adaptive | backstepping | pid | pid-dp): the preset
    of that name with the run's gains replacing the preset's; ValueError on unknown kinds or gains."""
    spec = preset(kind)
    if not gains:
        return spec
    changes = {
        k: (tuple(float(x) for x in v) if isinstance(v, list | tuple) else v) for k, v in gains.items()
    }
    try:
        return spec.with_gains(**changes)
    except TypeError as exc:
        raise ValueError(f"gains for {kind}: {exc}") from None


class _FaultyNoise:
    """Stands in for the session's noise generator; rewrites this chunk's normals to inject a fault.

    The sensors read `x + noise_sd * n` (then quantise): a NaN normal gives a NaN reading, a
    huge one an out-of-range reading, and n = (x_stuck - x_true) / noise_sd a frozen reading.
    """

    def __init__(self, session: SimRigSession, rng: np.random.Generator, fault: SensorFault) -> None:
        self.session = session
        self.rng = rng
        self.fault = fault
        self.stuck_x: float | None = None

    def standard_normal(self, size: tuple[int, int]) -> NDArray[np.float64]:
        noise = self.rng.standard_normal(size)
        s, f = self.session, self.fault
        k0 = s.tick
        onset = int(math.ceil(f.t_s / s.dt_s - 1e-9))
        rows = np.arange(k0, k0 + size[0]) >= onset
        if not rows.any():
            return noise
        i = f.actuator
        plant = s.sim.plant
        if f.kind == "position_nan":
            noise[rows, i] = np.nan
        elif f.kind == "pressure_nan":
            noise[rows, 2 + 2 * i] = np.nan
        elif f.kind == "position_out_of_range":
            noise[rows, i] = 0.5 / max(plant.position_noise_m, 1e-12)  # reads half a metre off
        elif f.kind == "pressure_out_of_range":
            noise[rows, 2 + 2 * i] = 500e5 / max(plant.pressure_noise_pa, 1e-12)  # 500 bar off
        elif f.kind == "position_stuck":
            if self.stuck_x is None:
                last = s.sim.recording(max(k0 - 1, 0)).x_m
                self.stuck_x = float(last[-1, i]) if last.shape[0] else float(s.sim.state_vector[6 * i + Y_X])
            x_seen = s.sim.sensed_position(i)  # what the sensor samples this tick (its latency applied)
            noise[rows, i] = (self.stuck_x - x_seen) / max(plant.position_noise_m, 1e-12)
        return noise


class SimRigSession(RigSession):
    """One run on a private copy of the simulated plant."""

    def __init__(self, spec: RunSpec) -> None:
        imp = dict(spec.imperfections or {})
        plant = plant_from_options(spec.plant if spec.plant is not None else spec.rig.get("plant"), imp)
        controller = controller_from_claim(spec.controller_kind, spec.gains)
        self.fault = SensorFault.from_options(imp)
        if self.fault is not None and self.fault.kind.startswith("position") and plant.position_noise_m <= 0:
            raise ValueError("position sensor faults need a sensor with noise (position_noise_m > 0)")
        if self.fault is not None and self.fault.kind.startswith("pressure") and plant.pressure_noise_pa <= 0:
            raise ValueError("pressure sensor faults need a sensor with noise (pressure_noise_pa > 0)")
        seed = int(imp.get("seed", spec.run_id))
        # ReferenceSamples is frozen; SimulatedRigSession only reads the arrays (its Protocol says settable)
        self.sim = SimulatedRigSession(spec.reference, plant, controller, spec.limits, seed=seed)  # type: ignore[arg-type]
        self.dt_s = float(self.sim.dt_s)
        self.n_ticks = int(self.sim.t_s.size)
        if self.fault is not None:
            self.sim._rng = _FaultyNoise(self, self.sim._rng, self.fault)  # type: ignore[assignment]

    @property
    def tick(self) -> int:
        return int(self.sim.ticks_done)

    @property
    def state(self) -> NDArray[np.float64]:
        return self.sim.supervisor

    @property
    def limits(self) -> NDArray[np.float64]:
        return self.sim.limits

    @property
    def done(self) -> bool:
        return bool(self.sim.finished) or super().done

    def readiness(self) -> Readiness:
        return Readiness(
            True, "simulated rig: plant at rest at the reference start, hydraulics on, no e-stop"
        )

    def measure(self) -> NDArray[np.float64]:
        y = self.sim.state_vector
        meas = np.array([[y[6 * i + Y_X], y[6 * i + Y_PA], y[6 * i + Y_PB]] for i in range(2)])
        f = self.fault
        if f is not None and f.t_s <= self.tick * self.dt_s:  # a broken transducer reads broken at rest too
            col = 0 if f.kind.startswith("position") else 1
            if f.kind.endswith("nan"):
                meas[f.actuator, col] = np.nan
            elif f.kind.endswith("out_of_range"):
                meas[f.actuator, col] += 0.5 if col == 0 else 500e5
        return meas

    def advance(self, n_ticks: int) -> int:
        if self.fault is not None and self.fault.kind == "position_stuck":
            # a frozen reading needs the true state of every tick: step one tick at a time after the onset
            onset = int(math.ceil(self.fault.t_s / self.dt_s - 1e-9))
            if self.tick + n_ticks > onset:
                ran = 0
                if self.tick < onset:
                    ran += self.sim.advance(onset - self.tick).n_ticks
                while ran < n_ticks and not self.done:
                    step = self.sim.advance(1).n_ticks
                    if step == 0:
                        break
                    ran += step
                return ran
        return int(self.sim.advance(n_ticks).n_ticks)

    def recording(self) -> RunRecording:
        return self.sim.recording()

    def window(self, n_last: int) -> dict[str, NDArray[np.float64]]:
        rec = self.sim.recording(max(self.tick - n_last, 0))
        return {
            "t_s": rec.t_s,
            "ref_x_m": rec.ref_x_m,
            "x_m": rec.x_m,
            "u_v": rec.u_v,
            "p_a_pa": rec.p_a_pa,
            "p_b_pa": rec.p_b_pa,
        }

    def end_reason(self) -> str | None:
        return self.sim.reason()


class SimRigBackend(RigBackend):
    """Simulated rigs: any number of workers may serve one (each has its own plant)."""

    kind = "sim"

    def open(self, spec: RunSpec) -> RigSession:
        return SimRigSession(spec)

    def warm_up(self) -> None:
        """Compile the closed-loop kernel once (numba, cached on disk) before claiming anything."""
        n = 20
        t = np.arange(n) / LOOP_RATE_HZ
        x = np.full((n, 2), PlantParams().stroke_m / 2.0)
        z = np.zeros((n, 2))
        ref = ReferenceSamples(t, x, z, z, z)
        for spec in (controller_from_claim("backstepping", {}), ControllerSpec(name="pid", kind="pid")):
            session = SimulatedRigSession(ref, PlantParams(), spec)  # type: ignore[arg-type]
            session.advance(n)
