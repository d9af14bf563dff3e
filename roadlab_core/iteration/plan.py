"""The steps of a drive iteration on a rig, one run at a time: identification noise, FRF, drives, stop.

Pure: every function takes the previous run's drive/response arrays and returns the next drive or
the decision to stop, so the same steps serve the simulated-rig driver (rig_worker.drive_iteration,
which plays each drive at once) and the server, which plays each drive as a queued run on a rig
and takes the next step when the run has reported (server/iterations). Drives are (N, 2) actuator
displacements about mid-stroke [m] at `rate_hz`, responses and targets (N, p) [response unit].

Order (as MTS RPC / Siemens TWR do):
1. probe: independent band-limited noise per actuator at `probe_level` of the rig's stroke;
2. identification at test level: each actuator's noise rms is that of the drive the probe's
   inverse predicts for the target (scaled into the limits if needed);
3. the first drive at `first_level` x Z r, then d_{k+1} = d_k + alpha Z (r - y_k), the FRF
   re-estimated with each run's pair, until `stop_reason` says why to stop.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from roadlab_core.errors import InvalidInput
from roadlab_core.iteration.frf import FrfEstimate, estimate_frf, frf_from_spectra
from roadlab_core.iteration.inverse import InverseModel, regularised_inverse
from roadlab_core.iteration.update import DriveLimits, DriveStep, StopRules, limit_step
from roadlab_core.loop_rate import LOOP_RATE_HZ
from roadlab_core.rig_description import RESPONSE_NAMES
from roadlab_core.signal.envelope import RigEnvelope
from roadlab_core.signal.reference import fade_envelope

DEFAULT_CHANNELS = ("axle_front_acc", "axle_rear_acc")
LIMIT_USE = 0.9  # drives may use this share of the envelope's stroke, velocity and acceleration [1]
DRIVE_NAMES = ("front", "rear")  # the two actuators, in drive-column order
MIN_TARGET_S, MAX_TARGET_S = 10.0, 600.0  # target length accepted [s]
MIN_TARGET_RATE_HZ = 100.0  # the corrected band (up to 30-40 Hz) needs at least this sample rate [Hz]
DRIVE_BANDWIDTH_HZ = 60.0  # B-spline bandwidth of a drive's reference: above the 40 Hz noise band [Hz]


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
    limit_share: float = LIMIT_USE  # share of the rig's limits a drive may use [1]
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
        for name in ("alpha", "first_level", "probe_level", "limit_share"):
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


def resample_target(
    series: Sequence[tuple[NDArray[np.float64], NDArray[np.float64]]], rate_hz: float = LOOP_RATE_HZ
) -> NDArray[np.float64]:
    """The target (N, p) on a uniform grid at `rate_hz` over the span all channels share, from each
    channel's (t [s], values); InvalidInput naming what is wrong (non-uniform, too short or long, too slow)."""
    for t, y in series:
        if t.size < 2 or not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
            raise InvalidInput("values must be finite, at least two samples")
        dt = np.diff(t)
        if np.any(dt <= 0):
            raise InvalidInput(f"time must be strictly increasing (row {int(np.argmax(dt <= 0)) + 3})")
        if dt.max() > 1.5 * np.median(dt):
            raise InvalidInput(f"samples are not uniform (a gap of {dt.max():.4g} s); resample it first")
        rate = 1.0 / float(np.median(dt))
        if rate < MIN_TARGET_RATE_HZ:
            raise InvalidInput(f"sampled at {rate:.3g} Hz; the rig's band needs >= {MIN_TARGET_RATE_HZ:g} Hz")
    t0 = max(float(t[0]) for t, _ in series)
    span = min(float(t[-1]) for t, _ in series) - t0
    if not (MIN_TARGET_S <= span <= MAX_TARGET_S):
        raise InvalidInput(f"{span:.3g} s long; drive iteration takes {MIN_TARGET_S:g}..{MAX_TARGET_S:.0f} s")
    grid = t0 + np.arange(int(math.floor(span * rate_hz)) + 1) / rate_hz
    return np.stack([np.interp(grid, t, y) for t, y in series], axis=1)


def faded_target(target: NDArray[np.float64], fade_s: float, rate_hz: float) -> NDArray[np.float64]:
    """The target faded in and out as every reference is (the same C^3 ramp over `fade_s`): the rig
    fades each drive, so the ends of a field recording could never be replicated, and the updates
    would pile drive into them."""
    t = np.arange(target.shape[0]) / rate_hz
    return target * fade_envelope(t, float(t[-1]), fade_s)[0][:, None]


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


def fit_to_limits(drive: NDArray[np.float64], limits: DriveLimits, rate_hz: float) -> NDArray[np.float64]:
    """Scale a drive down (one factor) until it is inside the limits."""
    v = np.gradient(drive, 1.0 / rate_hz, axis=0)
    a = np.gradient(v, 1.0 / rate_hz, axis=0)
    factors = [1.0]
    for peak, lim in ((np.max(np.abs(drive)), limits.max_abs), (np.max(np.abs(v)), limits.max_velocity),
                      (np.max(np.abs(a)), limits.max_acceleration)):  # fmt: skip
        if lim is not None and peak > 0:
            factors.append(lim / peak)
    return drive * min(factors)


def identification_noise(
    s: IterationSettings, rms: Sequence[float], seed: int, limits: DriveLimits, rate_hz: float
) -> NDArray[np.float64]:
    """The identification drive: `s.identification_s` of band-limited noise of `rms` [m] per actuator, within the limits."""
    n = int(round(s.identification_s * rate_hz))
    return fit_to_limits(band_limited_noise(n, rate_hz, s.noise_band_hz, rms, seed), limits, rate_hz)


def probe_noise(s: IterationSettings, limits: DriveLimits, rate_hz: float) -> NDArray[np.float64]:
    """The probe: noise at `probe_level` of the stroke available (as 3 sigma), the same on both actuators."""
    rms = s.probe_level * (limits.max_abs or 0.01) / 3.0
    return identification_noise(s, [rms, rms], s.seed, limits, rate_hz)


def noise_frf(
    s: IterationSettings, noise: NDArray[np.float64], response: NDArray[np.float64], rate_hz: float
) -> FrfEstimate:
    """H1 of an identification run, without its fades (they are not stationary)."""
    k = int(round((s.fade_s + 0.5) * rate_hz))
    return estimate_frf(noise[k:-k], response[k:-k], rate_hz, segment_s=s.segment_s)


def pair_frf(
    s: IterationSettings, drive: NDArray[np.float64], response: NDArray[np.float64], rate_hz: float
) -> FrfEstimate:
    """H1 of one iteration's drive/response pair, without the reference's fades."""
    k = int(round(s.fade_s * rate_hz))
    return estimate_frf(drive[k:-k], response[k:-k], rate_hz, segment_s=s.segment_s)


def inverse_of(s: IterationSettings, frf: FrfEstimate) -> InverseModel:
    return regularised_inverse(
        frf, s.band_hz, method=s.method, regularisation=s.regularisation, min_coherence=s.min_coherence
    )


def test_level_rms(
    s: IterationSettings, probe: FrfEstimate, target: NDArray[np.float64], rate_hz: float
) -> tuple[float, ...]:
    """Each actuator's rms [m] of the drive the probe's inverse predicts for the target (at least 10 um)."""
    predicted = inverse_of(s, probe).apply(target, rate_hz)
    return tuple(float(max(np.sqrt(np.mean(predicted[:, i] ** 2)), 1e-5)) for i in range(predicted.shape[1]))


def first_drive(
    s: IterationSettings,
    inverse: InverseModel,
    target: NDArray[np.float64],
    limits: DriveLimits,
    rate_hz: float,
) -> DriveStep:
    """D0 = first_level x Z r, shortened into the limits."""
    first = inverse.apply(target, rate_hz, s.first_level)
    return limit_step(np.zeros_like(first), first, rate_hz, limits)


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
        "drives": list(DRIVE_NAMES),
    }


def drive_limits(envelope: RigEnvelope, share: float = LIMIT_USE) -> DriveLimits:
    """The drive limits: `share` of the envelope's free excursion from mid-stroke, velocity and acceleration."""
    return DriveLimits(
        max_abs=share * envelope.excursion_available_m,
        max_velocity=share * envelope.max_velocity_m_s,
        max_acceleration=share * envelope.max_acceleration_m_s2,
    )


def frf_to_npz(frf: FrfEstimate) -> bytes:
    """The estimate's spectral matrices as npz bytes (what merging with later pairs needs)."""
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        frequency_hz=frf.frequency_hz,
        gxx=frf.gxx,
        gyx=frf.gyx,
        gyy=frf.gyy,
        n_averages=np.int64(frf.n_averages),
        segment_length=np.int64(frf.segment_length),
        rate_hz=np.float64(frf.rate_hz),
    )
    return buf.getvalue()


def frf_from_npz(data: bytes) -> FrfEstimate:
    """The estimate `frf_to_npz` stored (H1 and coherence recomputed from its spectra)."""
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        return frf_from_spectra(
            np.asarray(z["frequency_hz"], dtype=float),
            np.asarray(z["gxx"], dtype=complex),
            np.asarray(z["gyx"], dtype=complex),
            np.asarray(z["gyy"], dtype=float),
            int(z["n_averages"]),
            int(z["segment_length"]),
            float(z["rate_hz"]),
        )
