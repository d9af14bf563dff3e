"""Drive iteration on the simulated rig: identification, first drive, iterations, each a run through the real loop.

Every drive is a displacement reference made rig-safe by the reference shaping (fades, stroke,
velocity and acceleration limits: refused, never scaled), checked by the worker's pre-flight,
and played by `SimulatedRigSession`: controller + safety supervisor + plant, as a worker runs
it. A run that the supervisor trips ends the iteration with the trip's reason.

Steps (as MTS RPC / Siemens TWR do):
1. identification: band-limited random noise, independent per actuator, faded in and out. A
   probe at a low level gives a first FRF; the identification run is at test level: each
   actuator's noise rms is that of the drive the probe's inverse predicts for the target
   (capped by the rig's limits);
2. the regularised inverse of the H1 estimate (roadlab_core.iteration);
3. the first drive at a reduced level, then d_{k+1} = d_k + alpha Z (r - y_k) until the stop
   rules hold; the FRF is re-estimated with each iteration's drive/response pair.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rig_worker.controllers.datasheet import RigDatasheet
from rig_worker.controllers.spec import ControllerSpec
from rig_worker.plant.params import PlantParams
from rig_worker.safety.preflight import Envelope, check_reference
from rig_worker.sim.design import datasheet_for
from rig_worker.sim.session import SimulatedRigSession
from roadlab_core.errors import InvalidInput, RoadLabError
from roadlab_core.iteration import (
    DriveLimits,
    FrfEstimate,
    InverseModel,
    IterationResult,
    IterationStep,
    iterate,
    merge_frf,
)
from roadlab_core.iteration.plan import (
    DEFAULT_CHANNELS,
    DRIVE_BANDWIDTH_HZ,
    LIMIT_USE,
    IterationSettings,
    drive_limits,
    frf_dict,
    identification_noise,
    inverse_of,
    noise_frf,
    pair_frf,
    probe_noise,
    test_level_rms,
)
from roadlab_core.loop_rate import LOOP_RATE_HZ
from roadlab_core.signal.envelope import RigEnvelope
from roadlab_core.signal.reference import ShapingOptions, channel_pair, shape_reference
from roadlab_core.signal.sampled_displacement import SampledDisplacement
from roadlab_core.wire.reference_samples import ReferenceSamples
from roadlab_core.wire.run_recording import RunRecording


class RunRefused(RoadLabError):
    """A drive the rig would not play (reference shaping or pre-flight refused it) or a run that tripped."""


@dataclass(frozen=True)
class PlayedRun:
    """One drive played on the rig: its reference, recording and the selected response channels (N, p)."""

    label: str
    reference: ReferenceSamples
    recording: RunRecording
    response: NDArray[np.float64]
    wall_s: float


class SimulatedRig:
    """Plays drives (displacement about mid-stroke, (N, 2) m at the loop rate) on the simulated rig.

    plant : the true rig; controller : the inner loop; envelope : the rig's limits (reference
    shaping and pre-flight); datasheet : the controller's design model (default: what a lab knows
    of `plant`). Each run gets its own sensor-noise seed.
    """

    def __init__(
        self,
        plant: PlantParams,
        controller: ControllerSpec,
        envelope: RigEnvelope,
        *,
        channels: Sequence[str] = DEFAULT_CHANNELS,
        fade_s: float = 1.0,
        seed: int = 1,
        datasheet: RigDatasheet | None = None,
        bandwidth_hz: float = DRIVE_BANDWIDTH_HZ,
    ) -> None:
        if not plant.with_bike:
            raise InvalidInput("drive iteration needs the bike's responses: the rig has with_bike=false")
        self.plant = plant
        self.controller = controller
        self.envelope = envelope
        self.channels = tuple(channels)
        self.fade_s = fade_s
        self.datasheet = datasheet or datasheet_for(plant)
        self.bandwidth_hz = bandwidth_hz
        self._seed = seed
        self.runs: list[PlayedRun] = []
        self.preflight = Envelope(
            stroke_m=envelope.stroke_m,
            mid_stroke_m=envelope.mid_stroke_m,
            stroke_margin_m=envelope.margin_m,
            max_velocity_m_s=envelope.max_velocity_m_s,
            max_acceleration_m_s2=envelope.max_acceleration_m_s2,
        )

    def limits(self, share: float = LIMIT_USE) -> DriveLimits:
        return drive_limits(self.envelope, share)

    def reference_for(self, drive: NDArray[np.float64]) -> ReferenceSamples:
        """The rig-safe reference of a drive, or RunRefused with the shaping's or pre-flight's reason."""
        d = np.asarray(drive, dtype=float)
        t = np.arange(d.shape[0]) / LOOP_RATE_HZ
        mid = self.envelope.mid_stroke_m
        front = SampledDisplacement(t, mid + d[:, 0], self.bandwidth_hz)
        rear = SampledDisplacement(t, mid + d[:, 1], self.bandwidth_hz)
        try:
            shaped = shape_reference(
                *channel_pair(front, rear), self.envelope, ShapingOptions(fade_s=self.fade_s)
            )
        except InvalidInput as exc:
            raise RunRefused(f"the drive is not rig-safe: {exc.detail}") from None
        samples = shaped.sample(LOOP_RATE_HZ)
        failed = [c for c in check_reference(samples, self.preflight) if not c.ok]
        if failed:
            raise RunRefused(
                "pre-flight refused the drive: " + "; ".join(f"{c.name}: {c.detail}" for c in failed)
            )
        return samples

    def play(self, drive: NDArray[np.float64], label: str = "run") -> PlayedRun:
        """Run the drive through controller + supervisor + plant; the response channels (N, p)."""
        n = int(np.asarray(drive).shape[0])
        samples = self.reference_for(drive)
        self._seed += 1
        session = SimulatedRigSession(
            samples,  # type: ignore[arg-type]  # ReferenceSamples' read-only fields are all the loop reads
            self.plant,
            self.controller,
            seed=self._seed,
            datasheet=self.datasheet,
        )
        t0 = time.perf_counter()
        while not session.finished:
            session.advance(50_000)
        if session.status != "completed":
            raise RunRefused(
                f"{label}: the run ended {session.status}: {session.reason() or 'no reason recorded'}"
            )
        rec = session.recording()
        resp = np.stack([rec.response_channel(c) for c in self.channels], axis=1)
        out = np.zeros((n, len(self.channels)))
        m = min(n, resp.shape[0])
        out[:m] = resp[:m]
        run = PlayedRun(label, samples, rec, out, time.perf_counter() - t0)
        self.runs.append(run)
        return run


@dataclass(frozen=True)
class DriveIteration:
    """The outcome: the FRF used, the iterations and the runs played."""

    frf: FrfEstimate
    inverse: InverseModel
    result: IterationResult
    identification_runs: int
    runs: int
    wall_s: float
    rig_s: float  # simulated rig time of every run [s]
    noise_rms_m: tuple[float, float]

    def to_dict(self) -> dict[str, Any]:
        band = (self.frf.frequency_hz >= self.inverse.band_hz[0]) & (
            self.frf.frequency_hz <= self.inverse.band_hz[1]
        )
        return {
            "converged": self.result.converged,
            "stop_reason": self.result.stop_reason,
            "unmet": self.result.unmet,
            "best_index": self.result.best_index,
            "iterations": [s.to_dict() for s in self.result.steps],
            "identification": {
                "runs": self.identification_runs,
                "noise_rms_m": list(self.noise_rms_m),
                "n_averages": self.frf.n_averages,
                "min_coherence_in_band": [float(c) for c in np.min(self.frf.coherence[band], axis=0)],
                "lines_corrected": self.inverse.active_lines,
            },
            "frf": frf_dict(self.frf, self.inverse.band_hz),
            "runs": self.runs,
            "rig_s": self.rig_s,
            "wall_s": self.wall_s,
        }


def run_drive_iteration(
    rig: SimulatedRig,
    target: NDArray[np.float64],
    settings: IterationSettings | None = None,
    *,
    on_step: Callable[[IterationStep], None] | None = None,
) -> DriveIteration:
    """Identify, then iterate the drive until `target` (N, p) in the rig's channels is replicated."""
    s = settings or IterationSettings(channels=rig.channels)
    if tuple(s.channels) != rig.channels:
        raise InvalidInput("the settings' channels differ from the rig's")
    r = np.asarray(target, dtype=float)
    if r.ndim != 2 or r.shape[1] != len(rig.channels) or not np.all(np.isfinite(r)):
        raise InvalidInput(f"target must be a finite (N, {len(rig.channels)}) array, got shape {r.shape}")
    t0 = time.perf_counter()
    rate = LOOP_RATE_HZ
    limits = rig.limits(s.limit_share)

    def identify(noise: NDArray[np.float64], label: str) -> FrfEstimate:
        return noise_frf(s, noise, rig.play(noise, label).response, rate)

    # probe at a low level, then the identification at test level (the rms the target needs)
    probe = identify(probe_noise(s, limits, rate), "identification probe")
    test_rms = test_level_rms(s, probe, r, rate)
    frf = identify(identification_noise(s, test_rms, s.seed + 1, limits, rate), "identification")
    pairs = [frf]
    inverse = inverse_of(s, frf)

    def play(drive: NDArray[np.float64]) -> NDArray[np.float64]:
        return rig.play(drive, f"iteration {len(rig.runs) - 2}").response

    def refine(
        drive: NDArray[np.float64], response: NDArray[np.float64], _current: InverseModel
    ) -> InverseModel:
        pairs.append(pair_frf(s, drive, response, rate))
        return inverse_of(s, merge_frf(pairs))

    result = iterate(
        play,
        r,
        inverse,
        rate,
        names=rig.channels,
        alpha=s.alpha,
        first_level=s.first_level,
        limits=limits,
        stop=s.stop,
        refine=refine if s.refine else None,
        on_step=on_step,
        score_band_hz=s.band_hz,
    )
    final = merge_frf(pairs)
    return DriveIteration(
        frf=final,
        inverse=inverse_of(s, final),
        result=result,
        identification_runs=2,
        runs=len(rig.runs),
        wall_s=time.perf_counter() - t0,
        rig_s=sum(run.recording.n for run in rig.runs) / rate,
        noise_rms_m=(float(test_rms[0]), float(test_rms[1])),
    )
