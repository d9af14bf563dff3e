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

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rig_worker.controllers.datasheet import RigDatasheet
from rig_worker.controllers.spec import ControllerSpec
from rig_worker.plant.params import PlantParams
from rig_worker.safety.preflight import Envelope, check_reference
from rig_worker.sim.design import datasheet_for
from rig_worker.sim.session import RESPONSE_NAMES, SimulatedRigSession
from roadlab_core.errors import InvalidInput, RoadLabError
from roadlab_core.iteration import (
    DriveLimits,
    FrfEstimate,
    InverseModel,
    IterationResult,
    IterationStep,
    StopRules,
    estimate_frf,
    iterate,
    merge_frf,
    regularised_inverse,
)
from roadlab_core.loop_rate import LOOP_RATE_HZ
from roadlab_core.signal.envelope import RigEnvelope
from roadlab_core.signal.reference import ShapingOptions, channel_pair, shape_reference
from roadlab_core.signal.sampled_displacement import SampledDisplacement
from roadlab_core.wire.reference_samples import ReferenceSamples
from roadlab_core.wire.run_recording import RunRecording

DEFAULT_CHANNELS = ("axle_front_acc", "axle_rear_acc")
LIMIT_USE = 0.9  # drives may use this share of the envelope's stroke, velocity and acceleration [1]


class RunRefused(RoadLabError):
    """A drive the rig would not play (reference shaping or pre-flight refused it) or a run that tripped."""


@dataclass(frozen=True)
class IterationSettings:
    """Tunables of one drive iteration (units in the names; see the module docstring)."""

    channels: tuple[str, ...] = DEFAULT_CHANNELS
    band_hz: tuple[float, float] = (0.5, 30.0)  # corrected band
    noise_band_hz: tuple[float, float] = (0.3, 40.0)  # identification noise
    identification_s: float = 60.0
    probe_level: float = 0.2  # probe noise at this share of the rig's limits [1]
    segment_s: float = 2.0  # Welch segments of the FRF [s]
    method: str = "tikhonov"
    regularisation: float = 0.05
    min_coherence: float = 0.5
    alpha: float = 0.8
    first_level: float = 0.5
    refine: bool = True  # re-estimate the FRF with each iteration's pair
    fade_s: float = 1.0
    stop: StopRules = field(default_factory=lambda: StopRules(rms_error=0.05, damage_tolerance=0.1))
    seed: int = 1

    def __post_init__(self) -> None:
        unknown = [c for c in self.channels if c not in RESPONSE_NAMES]
        if unknown or not self.channels:
            raise InvalidInput(
                f"response channel(s) {', '.join(unknown) or '(none)'}: the simulated rig records {', '.join(RESPONSE_NAMES)}"
            )
        if len(set(self.channels)) != len(self.channels):
            raise InvalidInput("response channels must be distinct")
        if not (5.0 <= self.identification_s <= 3600.0):
            raise InvalidInput(f"identification_s must be 5..3600 s, got {self.identification_s!r}")
        for name in ("alpha", "first_level", "probe_level"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0 < v <= 1):
                raise InvalidInput(f"{name} must be in (0, 1], got {v!r}")
        lo, hi = self.band_hz
        nlo, nhi = self.noise_band_hz
        if not (0 < nlo <= lo < hi <= nhi < LOOP_RATE_HZ / 2):
            raise InvalidInput(
                f"bands must satisfy 0 < noise low <= low < high <= noise high < {LOOP_RATE_HZ / 2:g} Hz, "
                f"got band {self.band_hz!r}, noise band {self.noise_band_hz!r}"
            )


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
        bandwidth_hz: float = 60.0,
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
        e = self.envelope
        return DriveLimits(
            max_abs=share * e.excursion_available_m,
            max_velocity=share * e.max_velocity_m_s,
            max_acceleration=share * e.max_acceleration_m_s2,
        )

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


def band_limited_noise(
    n: int, rate_hz: float, band_hz: tuple[float, float], rms: Sequence[float], seed: int
) -> NDArray[np.float64]:
    """(n, len(rms)) independent Gaussian noise, brick-wall band-limited in the frequency domain, given rms each."""
    rng = np.random.default_rng(seed)
    f = np.fft.rfftfreq(n, 1.0 / rate_hz)
    keep = (f >= band_hz[0]) & (f <= band_hz[1])
    out = np.empty((n, len(rms)))
    for i, level in enumerate(rms):
        spec = np.fft.rfft(rng.standard_normal(n))
        spec[~keep] = 0.0
        x = np.fft.irfft(spec, n=n)
        out[:, i] = x * (level / np.sqrt(np.mean(x * x)))
    return out


def _fit_to_limits(drive: NDArray[np.float64], limits: DriveLimits, rate_hz: float) -> NDArray[np.float64]:
    """Scale a drive down (one factor) until it is inside the limits."""
    v = np.gradient(drive, 1.0 / rate_hz, axis=0)
    a = np.gradient(v, 1.0 / rate_hz, axis=0)
    factors = [1.0]
    for peak, lim in ((np.max(np.abs(drive)), limits.max_abs), (np.max(np.abs(v)), limits.max_velocity),
                      (np.max(np.abs(a)), limits.max_acceleration)):  # fmt: skip
        if lim is not None and peak > 0:
            factors.append(lim / peak)
    return drive * min(factors)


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


def frf_dict(frf: FrfEstimate, band_hz: tuple[float, float]) -> dict[str, Any]:
    """The FRF on its lines up to 1.5 x the band's top, for plots: magnitude [response unit per m],
    phase [deg] per (response, drive) pair, coherence per response."""
    sel = (frf.frequency_hz > 0) & (frf.frequency_hz <= 1.5 * band_hz[1])
    h = frf.h[sel]
    return {
        "frequency_hz": frf.frequency_hz[sel].tolist(),
        "magnitude": np.abs(h).transpose(1, 2, 0).tolist(),  # [response][drive][line]
        "phase_deg": np.degrees(np.angle(h)).transpose(1, 2, 0).tolist(),
        "coherence": frf.coherence[sel].T.tolist(),  # [response][line]
        "drives": ["front", "rear"],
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
    limits = rig.limits()
    n_id = int(round(s.identification_s * rate))

    def identify(rms: Sequence[float], seed: int, label: str) -> FrfEstimate:
        noise = _fit_to_limits(band_limited_noise(n_id, rate, s.noise_band_hz, rms, seed), limits, rate)
        run = rig.play(noise, label)
        # the fades are not stationary: leave them out of the averages
        k = int(round((s.fade_s + 0.5) * rate))
        return estimate_frf(noise[k:-k], run.response[k:-k], rate, segment_s=s.segment_s)

    def inverse_of(frf: FrfEstimate) -> InverseModel:
        return regularised_inverse(
            frf, s.band_hz, method=s.method, regularisation=s.regularisation, min_coherence=s.min_coherence
        )

    # probe at a low level, then the identification at test level (the rms the target needs)
    probe_rms = s.probe_level * (limits.max_abs or 0.01) / 3.0
    probe = identify([probe_rms, probe_rms], s.seed, "identification probe")
    predicted = inverse_of(probe).apply(r, rate)
    test_rms = tuple(float(max(np.sqrt(np.mean(predicted[:, i] ** 2)), 1e-5)) for i in range(2))
    frf = identify(test_rms, s.seed + 1, "identification")
    pairs = [frf]
    inverse = inverse_of(frf)

    def play(drive: NDArray[np.float64]) -> NDArray[np.float64]:
        return rig.play(drive, f"iteration {len(rig.runs) - 2}").response

    def refine(
        drive: NDArray[np.float64], response: NDArray[np.float64], _current: InverseModel
    ) -> InverseModel:
        k = int(round(s.fade_s * rate))
        pairs.append(estimate_frf(drive[k:-k], response[k:-k], rate, segment_s=s.segment_s))
        return inverse_of(merge_frf(pairs))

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
        inverse=inverse_of(final),
        result=result,
        identification_runs=2,
        runs=len(rig.runs),
        wall_s=time.perf_counter() - t0,
        rig_s=sum(run.recording.n for run in rig.runs) / rate,
        noise_rms_m=(float(test_rms[0]), float(test_rms[1])),
    )
