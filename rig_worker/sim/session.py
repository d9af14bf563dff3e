"""Closed-loop simulation of the two-actuator rig: a resumable session and the one-call `simulate`.

`SimulatedRigSession` holds plant, sensor, I/O, controller and supervisor state and advances
in chunks (`advance(n_ticks)`), so a worker can heartbeat, check for an abort
(`request(code)` sets the supervisor's S_REQUEST between chunks) and publish live data.
`simulate(...)` runs a whole reference through it and returns a `SimulationResult`.
Chunked and one-shot runs are bit-identical (noise is drawn per tick from one generator).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from rig_worker.controllers.backstepping import law_parameters
from rig_worker.controllers.datasheet import RigDatasheet
from rig_worker.controllers.layout import KIND_BACKSTEPPING
from rig_worker.controllers.spec import ControllerSpec
from rig_worker.plant.model import (
    IO_HIST_N,
    IO_ROWS,
    IO_XHIST,
    Y_SIZE,
    Y_X,
    _latent_position,
    equilibrium_state,
)
from rig_worker.plant.params import P_XLAT, PlantParams
from rig_worker.plant.sensors import N_NOISE
from rig_worker.safety import runtime as rt
from rig_worker.safety.trips import trip_records
from rig_worker.sim.design import datasheet_for, true_over_design
from rig_worker.sim.kernel import (
    RESP_SIZE,
    RESP_STATES,
    STATUS_ENDED,
    STATUS_RUNNING,
    STATUS_UNSTABLE,
    _closed_loop_kernel,
)
from roadlab_core.rig_description import RESPONSE_NAMES, RESPONSE_UNITS
from roadlab_core.wire.run_recording import RunRecording

DEFAULT_SUBSTEPS = 4  # RK4 sub-steps per 1 ms tick (100 us ... 250 us: see docs/simulation.md)
DEFAULT_MARGIN_M = 2.5e-3  # software position limits this far inside the stroke
DEFAULT_FOLLOWING_ERROR_M = 0.02
DEFAULT_PRESSURE_MAX_PA = 240e5

# RESPONSE_NAMES / RESPONSE_UNITS (roadlab_core.rig_description): in RESP_STATES order


class ReferenceLike(Protocol):
    """What the loop needs of a reference (roadlab_core.signal.reference.ReferenceSamples has it)."""

    t_s: NDArray[np.float64]  # (N,) s, uniform spacing = loop period
    x_m: NDArray[np.float64]  # (N, 2) m, actuator coordinate
    v_m_s: NDArray[np.float64]
    a_m_s2: NDArray[np.float64]
    j_m_s3: NDArray[np.float64]


def default_limits(plant: PlantParams, dt_s: float = 1e-3) -> NDArray[np.float64]:
    """Supervisor limits for the simulated rig (safety.runtime.make_limits with sim defaults)."""
    return rt.make_limits(
        dt_s=dt_s,
        stroke_m=plant.stroke_m,
        margin_m=DEFAULT_MARGIN_M,
        following_error_m=DEFAULT_FOLLOWING_ERROR_M,
        pressure_max_pa=DEFAULT_PRESSURE_MAX_PA,
    )


@dataclass(frozen=True)
class SimulationChunk:
    """What one `advance` did: ticks [start_tick, start_tick + n_ticks) and the status after it."""

    start_tick: int
    n_ticks: int
    status: str  # "running", "completed", "tripped", "unstable"
    t_end_s: float


@dataclass(frozen=True)
class SimulationResult:
    """A finished (or ended early) closed-loop run.

    recording : the channels as uploaded by a worker (measured x, pressures, commands, theta)
    x_true_m : (N, 2) true piston positions (simulation only)
    status : "completed", "tripped" (supervisor ended it; see trips) or "unstable" (non-finite
        state, or the supervisor's oscillation detector found a limit cycle: trips says which)
    reason : one sentence when not completed
    ticks_done, ticks_planned : loop ticks run / in the reference
    wall_s : wall time of the loop (excluding compilation when warm)
    law_theta_final : (2, 3) normalised f1, f2, f3 the control law ended with (the recorded theta
        are the controller's estimates: the identifier's when it is on)
    """

    recording: RunRecording
    x_true_m: NDArray[np.float64]
    status: str
    reason: str | None
    trips: list[dict[str, Any]]
    ticks_done: int
    ticks_planned: int
    dt_s: float
    wall_s: float
    controller: ControllerSpec
    plant: PlantParams
    law_theta_final: NDArray[np.float64] = field(default_factory=lambda: np.ones((2, 3)))
    datasheet: RigDatasheet | None = None  # the design model the controller was built from

    @property
    def simulated_s(self) -> float:
        return self.ticks_done * self.dt_s

    @property
    def theta_final(self) -> NDArray[np.float64]:
        """(2, P) normalised estimates at the end."""
        return self.recording.theta[-1] if self.recording.n else np.full((2, 0), np.nan)


class SimulatedRigSession:
    """A resumable closed loop on the simulated rig.

    reference : ReferenceLike, sampled at the loop rate (uniform t_s), positions inside the stroke
    plant : the TRUE rig (the simulator's); the controller never sees it
    datasheet : the design model the controller is built from, default `datasheet_for(plant)`
        (what a lab knows of that rig: catalogue valve and oil, drawn geometry, weighed masses)
    controller : ControllerSpec
    limits : supervisor limits (L_SIZE,), default `default_limits(plant)`
    seed : seed of the sensor noise
    n_sub : RK4 sub-steps per tick
    hold_m : (2,) where a fade trip brings the pistons, default the first reference sample
    """

    def __init__(
        self,
        reference: ReferenceLike,
        plant: PlantParams,
        controller: ControllerSpec,
        limits: NDArray[np.float64] | None = None,
        *,
        seed: int = 0,
        n_sub: int = DEFAULT_SUBSTEPS,
        hold_m: tuple[float, float] | None = None,
        datasheet: RigDatasheet | None = None,
    ) -> None:
        t = np.ascontiguousarray(reference.t_s, dtype=float)
        per_tick = np.stack(
            [np.asarray(getattr(reference, n), dtype=float) for n in ("x_m", "v_m_s", "a_m_s2", "j_m_s3")],
            axis=-1,
        )
        if t.ndim != 1 or t.size < 2 or per_tick.shape != (t.size, 2, 4):
            raise ValueError("reference needs t_s (N,) with N >= 2 and x/v/a/jerk arrays of shape (N, 2)")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(per_tick))):
            raise ValueError("reference contains non-finite values")
        dt = float(t[1] - t[0])
        if not dt > 0 or np.max(np.abs(np.diff(t) - dt)) > 1e-6 * dt:
            raise ValueError("reference t_s must be uniformly spaced at the loop period")
        x = per_tick[:, :, 0]
        if np.min(x) < 0.0 or np.max(x) > plant.stroke_m:
            raise ValueError(
                f"reference positions span {np.min(x) * 1e3:.1f}..{np.max(x) * 1e3:.1f} mm, outside the "
                f"0..{plant.stroke_m * 1e3:.0f} mm stroke (actuator coordinate, 0 = retracted)"
            )
        if n_sub < 1:
            raise ValueError("n_sub must be >= 1")
        self.reference = np.ascontiguousarray(per_tick)
        self.t_s = t
        self.dt_s = dt
        self.n_sub = int(n_sub)
        self.plant = plant
        self.controller = controller
        self.limits = default_limits(plant, dt) if limits is None else np.asarray(limits, dtype=float)
        self._p = plant.to_array()
        self.datasheet = datasheet_for(plant) if datasheet is None else datasheet
        self._kind, self._cparams, self._cstate = controller.build(self.datasheet, dt)
        self.supervisor = rt.new_state()
        x0 = (float(x[0, 0]), float(x[0, 1]))
        self.hold_m = np.array(x0 if hold_m is None else hold_m, dtype=float)
        self._y = equilibrium_state(plant, x0)
        self._pfilt = np.array([[self._y[6 * i + 2], self._y[6 * i + 3]] for i in range(2)])
        self._udelay = np.zeros((IO_ROWS, 2))  # plant-side I/O state (model.IO_*)
        for i in range(2):  # the position sensor's history: at rest where the run starts
            self._udelay[IO_XHIST : IO_XHIST + IO_HIST_N, i] = self._y[6 * i]
        self._rng = np.random.default_rng(seed)
        n = t.size
        self._rec_ref = np.zeros((n, 2, 3))
        self._rec_meas = np.zeros((n, 2, 3))
        self._rec_u = np.zeros((n, 2))
        self._rec_theta = np.zeros((n, 2, 3))
        self._rec_x_true = np.zeros((n, 2))
        self._rec_resp = np.zeros((n, RESP_SIZE))
        self._resp_initial = self._y[list(RESP_STATES)].copy()  # velocities before the first tick
        self.ticks_done = 0
        self._status = STATUS_RUNNING
        self.wall_s = 0.0
        self._run_kernel(0, 0, np.zeros((0, N_NOISE)))  # compile / load the cached kernel outside the timing

    def _run_kernel(self, start: int, n: int, noise: NDArray[np.float64]) -> tuple[int, int]:
        done, status = _closed_loop_kernel(
            start, n, self.dt_s, self.n_sub, self.t_s, self.reference, noise, self._y, self._pfilt,
            self._udelay, self._p, self._kind, self._cparams, self._cstate, self.supervisor, self.limits,
            self.hold_m, self._rec_ref, self._rec_meas, self._rec_u, self._rec_theta, self._rec_x_true,
            self._rec_resp,
        )  # fmt: skip
        return int(done), int(status)

    # ---- control between chunks ----------------------------------------------------------------
    def request(self, code: int) -> None:
        """Ask the supervisor to end the run (runtime.REQUEST_CODES, e.g. TRIP_OPERATOR_ABORT)."""
        if code not in rt.REQUEST_CODES:
            raise ValueError(f"not a request code: {code}")
        self.supervisor[rt.S_REQUEST] = float(code)

    @property
    def finished(self) -> bool:
        return self._status != STATUS_RUNNING or self.ticks_done >= self.t_s.size

    @property
    def status(self) -> str:
        if self._status == STATUS_UNSTABLE or int(self.supervisor[rt.S_TRIP_CODE]) in rt.UNSTABLE_TRIPS:
            return "unstable"
        if self._status == STATUS_ENDED or self.supervisor[rt.S_TRIP_CODE] != rt.TRIP_NONE:
            return "tripped"
        return "completed" if self.ticks_done >= self.t_s.size else "running"

    @property
    def state_vector(self) -> NDArray[np.float64]:
        """Copy of the plant state (Y_SIZE,) (see rig_worker.plant.model)."""
        return self._y.copy()

    def sensed_position(self, i: int) -> float:
        """Actuator i's piston position as its position sensor samples it next tick, before noise and
        quantisation [m]: the state's x, or the x of `position_latency_s` ago when the rig has latency."""
        latency_ticks = self._p[P_XLAT] / self.dt_s
        if latency_ticks > 0.0:
            return float(_latent_position(self._udelay, i, latency_ticks, self.dt_s))
        return float(self._y[6 * i + Y_X])

    def advance(self, n_ticks: int) -> SimulationChunk:
        """Run up to n_ticks more loop ticks (fewer at the end or when the run ends)."""
        start = self.ticks_done
        if self.finished or n_ticks <= 0:
            return SimulationChunk(start, 0, self.status, float(self.t_s[max(start - 1, 0)]))
        n = int(min(n_ticks, self.t_s.size - start))
        noise = self._rng.standard_normal((n, N_NOISE))
        t0 = time.perf_counter()
        done, status = self._run_kernel(start, n, noise)
        self.wall_s += time.perf_counter() - t0
        self.ticks_done = start + done
        self._status = status
        return SimulationChunk(start, int(done), self.status, float(self.t_s[self.ticks_done - 1]))

    # ---- results --------------------------------------------------------------------------------
    def recording(self, start_tick: int = 0) -> RunRecording:
        """The channels of ticks [start_tick, ticks_done) as a RunRecording."""
        sl = slice(start_tick, self.ticks_done)
        names = self.controller.theta_names
        theta = self._rec_theta[sl, :, : len(names)]
        true = true_over_design(self.plant, self.datasheet)[: len(names)]
        return RunRecording(
            t_s=self.t_s[sl].copy(),
            ref_x_m=self._rec_ref[sl, :, 0].copy(),
            ref_v_m_s=self._rec_ref[sl, :, 1].copy(),
            ref_a_m_s2=self._rec_ref[sl, :, 2].copy(),
            x_m=self._rec_meas[sl, :, 0].copy(),
            p_a_pa=self._rec_meas[sl, :, 1].copy(),
            p_b_pa=self._rec_meas[sl, :, 2].copy(),
            u_v=self._rec_u[sl].copy(),
            theta=theta.copy(),
            theta_names=names,
            theta_true=np.tile(true, (2, 1)) if names else np.zeros((2, 0)),
            **self.response(start_tick),
        )

    def response(self, start_tick: int = 0) -> dict[str, Any]:
        """The bike's accelerations over ticks [start_tick, ticks_done) as RunRecording fields.

        Each tick's value is the mean acceleration over that tick, (v_end - v_start) / dt, from
        the velocity states the loop recorded (exact for the integrated motion, no filtering).
        Empty without the bike (no channels).
        """
        if not self.plant.with_bike:
            return {}
        start = min(max(start_tick, 0), self.ticks_done)
        before = self._resp_initial if start == 0 else self._rec_resp[start - 1]
        vel = np.vstack([before[None, :], self._rec_resp[start : self.ticks_done]])
        return {
            "response": np.diff(vel, axis=0) / self.dt_s,
            "response_names": RESPONSE_NAMES,
            "response_units": RESPONSE_UNITS,
        }

    def x_true(self) -> NDArray[np.float64]:
        return self._rec_x_true[: self.ticks_done].copy()

    def reason(self) -> str | None:
        if self._status == STATUS_UNSTABLE:
            return (
                f"the closed loop went numerically unstable at t = {self.t_s[self.ticks_done - 1]:.3f} s "
                "(non-finite command or plant state)"
            )
        records = trip_records(self.supervisor, self.limits)
        return "; ".join(r["message"] for r in records) if records else None

    def result(self) -> SimulationResult:
        return SimulationResult(
            recording=self.recording(),
            x_true_m=self.x_true(),
            status=self.status,
            reason=self.reason(),
            trips=trip_records(self.supervisor, self.limits),
            ticks_done=self.ticks_done,
            ticks_planned=int(self.t_s.size),
            dt_s=self.dt_s,
            wall_s=self.wall_s,
            controller=self.controller,
            plant=self.plant,
            law_theta_final=self.law_theta(),
            datasheet=self.datasheet,
        )

    def law_theta(self) -> NDArray[np.float64]:
        """(2, 3) normalised f1, f2, f3 the control law is using now (ones for PID). With the
        identifier on, the recorded theta are its physical estimates and this can differ."""
        if self._kind != KIND_BACKSTEPPING:
            return np.ones((2, 3))
        return law_parameters(self._cparams, self._cstate)


def simulate(
    reference_samples: ReferenceLike,
    plant_params: PlantParams,
    controller: ControllerSpec,
    limits: NDArray[np.float64] | None = None,
    *,
    seed: int = 0,
    n_sub: int = DEFAULT_SUBSTEPS,
    chunk_ticks: int = 100_000,
    datasheet: RigDatasheet | None = None,
) -> SimulationResult:
    """Run the whole reference in closed loop on the simulated rig (see SimulatedRigSession)."""
    session = SimulatedRigSession(
        reference_samples, plant_params, controller, limits, seed=seed, n_sub=n_sub, datasheet=datasheet
    )
    while not session.finished:
        session.advance(chunk_ticks)
    return session.result()


__all__ = [
    "SimulatedRigSession",
    "SimulationChunk",
    "SimulationResult",
    "default_limits",
    "simulate",
    "Y_SIZE",
]
