"""Reproducible preprocessing of one uniformly sampled channel before a harmonic fit.

The pipeline (each step optional) is, in this order:

1. ``detect_clipping`` - flags runs of samples stuck at the record's extreme values
   (sensor or ADC saturation). Detection only: the samples are not changed.
2. ``detrend`` (whole record) - removes the mean (``constant``) or a least-squares line (``linear``).
3. ``bandpass`` (whole record) - zero-phase Butterworth band-pass, designed as second-order
   sections and applied forwards and backwards (``scipy.signal.sosfiltfilt``). A design order
   of 4 gives a band-pass with 8 poles; run twice, the magnitude response is the square of a
   4th-order Butterworth band-pass (-6 dB at each cut-off, 48 dB/octave per edge far out)
   and the phase is exactly zero.
4. ``resample`` - polyphase resampling to a new rate (``scipy.signal.resample_poly``).
5. ``window`` - keeps [start_s, end_s), seconds from the first sample of the record.
6. ``detrend`` (window) - removes the window's own mean so the fit (no constant term) and the
   R^2 of Eq. 4 see a zero-mean signal.

Filtering the whole record before cutting the window keeps the filter's edge transients out
of the fitted window. Every step is stored as a :class:`PreprocessStep` with JSON-safe
parameters; :func:`apply_steps` replays a list of steps on the raw samples and reproduces the
preprocessed signal exactly (same operations, same order, same parameters).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal as sps

from roadlab_core.errors import InvalidInput

# Tunables (units in the comments)
DEFAULT_BAND_HZ = (0.5, 25.0)  # Hz, the rig's usable bandwidth
DEFAULT_FILTER_ORDER = 4  # Butterworth design order per sosfiltfilt pass
DEFAULT_MIN_PERIODS = 2.0  # the window must hold this many periods of the low cut-off
DEFAULT_CLIP_MIN_RUN = 3  # samples: a run this long at the record's max or min counts as clipping
TIME_TOLERANCE_S = 1e-9  # s, slack when comparing window bounds with the record length

STEP_NAMES = ("detect_clipping", "detrend", "bandpass", "resample", "window")


@dataclass(frozen=True)
class PreprocessStep:
    """One recorded preprocessing operation: ``name`` (one of STEP_NAMES) and JSON-safe ``params``."""

    name: str
    params: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "params": dict(self.params)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PreprocessStep:
        try:
            name = str(data["name"])
            params = dict(data.get("params") or {})
        except (KeyError, TypeError, AttributeError) as exc:
            raise InvalidInput(f"a preprocessing step needs 'name' and 'params': {data!r}") from exc
        if name not in STEP_NAMES:
            raise InvalidInput(f"unknown preprocessing step {name!r}; known: {', '.join(STEP_NAMES)}")
        return cls(name, params)


@dataclass(frozen=True)
class ClippingReport:
    """Runs of samples stuck at the record's maximum or minimum.

    runs : number of runs of at least ``min_run`` equal samples at the max or min
    clipped_samples : total samples in those runs
    fraction : clipped_samples / record length
    """

    runs: int
    clipped_samples: int
    fraction: float
    min_run: int

    @property
    def suspected(self) -> bool:
        return self.runs > 0

    def to_dict(self) -> dict[str, Any]:
        return {
            "runs": self.runs,
            "clipped_samples": self.clipped_samples,
            "fraction": self.fraction,
            "min_run": self.min_run,
            "suspected": self.suspected,
        }


@dataclass(frozen=True)
class Preprocessed:
    """A preprocessed window of one channel.

    samples : (M,) float, the signal in the channel's SI unit
    sample_rate_hz : Hz, after any resampling
    t0_s : s, time of samples[0] measured from the first sample of the raw record
    steps : the operations applied, in order; ``apply_steps(raw, fs, steps)`` reproduces this
    clipping : result of the clipping detector, if that step ran
    """

    samples: NDArray[np.float64]
    sample_rate_hz: float
    t0_s: float
    steps: tuple[PreprocessStep, ...]
    clipping: ClippingReport | None = None

    @property
    def n(self) -> int:
        return int(self.samples.size)

    @property
    def duration_s(self) -> float:
        return self.n / self.sample_rate_hz

    @property
    def time_s(self) -> NDArray[np.float64]:
        """(M,) float, seconds from the first raw sample."""
        return self.t0_s + np.arange(self.n) / self.sample_rate_hz

    @property
    def band_hz(self) -> tuple[float, float] | None:
        for step in self.steps:
            if step.name == "bandpass":
                return (float(step.params["low_hz"]), float(step.params["high_hz"]))
        return None

    def steps_as_dicts(self) -> list[dict[str, Any]]:
        return [s.to_dict() for s in self.steps]


# ---------------------------------------------------------------------------- public API


def preprocess(
    samples: ArrayLike,
    sample_rate_hz: float,
    *,
    band_hz: tuple[float, float] | None = DEFAULT_BAND_HZ,
    filter_order: int = DEFAULT_FILTER_ORDER,
    detrend: str | None = "linear",
    resample_hz: float | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    min_periods: float = DEFAULT_MIN_PERIODS,
    clip_min_run: int | None = DEFAULT_CLIP_MIN_RUN,
    remove_window_mean: bool = True,
) -> Preprocessed:
    """Build the standard step list from the arguments and apply it (see the module docstring).

    samples : (N,) float, raw channel in its SI unit, uniformly sampled at ``sample_rate_hz`` (Hz)
    band_hz : (low, high) Hz of the zero-phase band-pass, or None for no filter
    detrend : "linear", "constant" or None, applied to the whole record before filtering
    resample_hz : new sample rate (Hz) or None
    start_s, end_s : window in seconds from the first sample (None: record start / end)
    min_periods : the window must span at least this many periods of the low cut-off
    clip_min_run : run length (samples) for clipping detection, None to skip detection

    Raises InvalidInput with the reason on any parameter the record cannot satisfy.
    """
    steps: list[PreprocessStep] = []
    if clip_min_run is not None:
        steps.append(PreprocessStep("detect_clipping", {"min_run": int(clip_min_run)}))
    if detrend is not None:
        steps.append(PreprocessStep("detrend", {"type": detrend}))
    if band_hz is not None:
        low, high = (float(v) for v in band_hz)
        steps.append(
            PreprocessStep(
                "bandpass",
                {
                    "low_hz": low,
                    "high_hz": high,
                    "order": int(filter_order),
                    "design": "butterworth-sos",
                    "zero_phase": True,
                },
            )
        )
    if resample_hz is not None:
        steps.append(PreprocessStep("resample", {"rate_hz": float(resample_hz)}))
    if start_s is not None or end_s is not None:
        params: dict[str, Any] = {
            "start_s": float(start_s) if start_s is not None else 0.0,
            "end_s": float(end_s) if end_s is not None else None,
        }
        steps.append(PreprocessStep("window", params))
    if remove_window_mean:
        steps.append(PreprocessStep("detrend", {"type": "constant"}))
    result = apply_steps(samples, sample_rate_hz, steps)
    _check_min_periods(result, min_periods)
    return result


def apply_steps(
    samples: ArrayLike, sample_rate_hz: float, steps: Sequence[PreprocessStep | Mapping[str, Any]]
) -> Preprocessed:
    """Replay recorded steps on raw samples; the result is identical to the original preprocessing.

    samples : (N,) float raw channel; sample_rate_hz : Hz; steps : PreprocessStep or their dicts.
    """
    x = _validated_samples(samples)
    fs = _validated_rate(sample_rate_hz)
    t0_s = 0.0
    clipping: ClippingReport | None = None
    done: list[PreprocessStep] = []
    for raw_step in steps:
        step = raw_step if isinstance(raw_step, PreprocessStep) else PreprocessStep.from_dict(raw_step)
        p = step.params
        if step.name == "detect_clipping":
            clipping = detect_clipping(x, min_run=int(p.get("min_run", DEFAULT_CLIP_MIN_RUN)))
        elif step.name == "detrend":
            x = detrend_signal(x, str(p.get("type", "linear")))
        elif step.name == "bandpass":
            x = bandpass(x, fs, float(p["low_hz"]), float(p["high_hz"]), order=int(p.get("order", 4)))
        elif step.name == "resample":
            x, fs = resample(x, fs, float(p["rate_hz"]))
        elif step.name == "window":
            x, t_start = select_window(x, fs, t0_s, p.get("start_s"), p.get("end_s"))
            t0_s = t_start
        else:  # pragma: no cover - from_dict rejects unknown names
            raise InvalidInput(f"unknown preprocessing step {step.name!r}")
        done.append(step)
    return Preprocessed(samples=x, sample_rate_hz=fs, t0_s=t0_s, steps=tuple(done), clipping=clipping)


def detrend_signal(x: NDArray[np.float64], kind: str) -> NDArray[np.float64]:
    """Remove the mean ("constant") or the least-squares line ("linear") of x (N,)."""
    if kind not in ("constant", "linear"):
        raise InvalidInput(f"detrend type must be 'constant' or 'linear', not {kind!r}")
    if kind == "linear" and x.size < 2:
        raise InvalidInput("a linear detrend needs at least 2 samples")
    return np.asarray(sps.detrend(x, type=kind), dtype=float)


def bandpass(
    x: NDArray[np.float64],
    sample_rate_hz: float,
    low_hz: float,
    high_hz: float,
    order: int = DEFAULT_FILTER_ORDER,
) -> NDArray[np.float64]:
    """Zero-phase Butterworth band-pass (SOS design of ``order``, applied with sosfiltfilt).

    x : (N,) float; low_hz < high_hz, both inside (0, sample_rate_hz / 2). Returns (N,) float.
    """
    nyquist = sample_rate_hz / 2.0
    if not (np.isfinite(low_hz) and np.isfinite(high_hz)):
        raise InvalidInput("band edges must be finite numbers")
    if not 0.0 < low_hz < high_hz:
        raise InvalidInput(f"band must satisfy 0 < low < high, got {low_hz:g}..{high_hz:g} Hz")
    if high_hz >= nyquist:
        raise InvalidInput(
            f"band {low_hz:g}..{high_hz:g} Hz reaches the Nyquist frequency {nyquist:g} Hz "
            f"of a {sample_rate_hz:g} Hz record"
        )
    if not 1 <= order <= 12:
        raise InvalidInput(f"filter order must be between 1 and 12, got {order}")
    sos = sps.butter(order, [low_hz, high_hz], btype="bandpass", fs=sample_rate_hz, output="sos")
    padlen = 3 * (2 * len(sos) + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum()))
    if x.size <= padlen:
        raise InvalidInput(
            f"record of {x.size} samples is too short for the band-pass (needs more than {padlen})"
        )
    return np.asarray(sps.sosfiltfilt(sos, x), dtype=float)


def resample(
    x: NDArray[np.float64], sample_rate_hz: float, rate_hz: float
) -> tuple[NDArray[np.float64], float]:
    """Polyphase resampling of x (N,) from sample_rate_hz to rate_hz (rational ratio, denominator <= 1000).

    Returns (samples, actual_rate_hz); the actual rate equals rate_hz unless the ratio had to be
    approximated.
    """
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise InvalidInput(f"resample rate must be a positive number of Hz, got {rate_hz!r}")
    ratio = Fraction(rate_hz / sample_rate_hz).limit_denominator(1000)
    if ratio.numerator == 0 or ratio.numerator > 1000:
        raise InvalidInput(f"cannot resample {sample_rate_hz:g} Hz to {rate_hz:g} Hz (ratio out of range)")
    y = sps.resample_poly(x, ratio.numerator, ratio.denominator)
    return np.asarray(y, dtype=float), sample_rate_hz * ratio.numerator / ratio.denominator


def select_window(
    x: NDArray[np.float64], sample_rate_hz: float, t0_s: float, start_s: float | None, end_s: float | None
) -> tuple[NDArray[np.float64], float]:
    """Samples with start_s <= t < end_s, t in seconds from the first raw sample; returns (window, t_start_s)."""
    duration_s = x.size / sample_rate_hz
    start = 0.0 if start_s is None else float(start_s)
    end = duration_s if end_s is None else float(end_s)
    if not (np.isfinite(start) and np.isfinite(end)):
        raise InvalidInput("window start and end must be finite numbers of seconds")
    if (
        start < -TIME_TOLERANCE_S
        or end > t0_s + duration_s + TIME_TOLERANCE_S
        or start < t0_s - TIME_TOLERANCE_S
    ):
        raise InvalidInput(
            f"window {start:g}..{end:g} s lies outside the record, which spans "
            f"{t0_s:g}..{t0_s + duration_s:g} s"
        )
    if end <= start:
        raise InvalidInput(f"window end ({end:g} s) must be after its start ({start:g} s)")
    i0 = int(round((start - t0_s) * sample_rate_hz))
    i1 = min(int(round((end - t0_s) * sample_rate_hz)), x.size)
    if i1 - i0 < 2:
        raise InvalidInput(f"window {start:g}..{end:g} s holds fewer than 2 samples")
    return x[i0:i1].copy(), t0_s + i0 / sample_rate_hz


def detect_clipping(x: NDArray[np.float64], min_run: int = DEFAULT_CLIP_MIN_RUN) -> ClippingReport:
    """Count runs of >= min_run consecutive samples equal to the record's max or min (saturation)."""
    if min_run < 2:
        raise InvalidInput(f"clipping run length must be at least 2 samples, got {min_run}")
    if x.size == 0:
        return ClippingReport(0, 0, 0.0, min_run)
    hi, lo = float(x.max()), float(x.min())
    runs = clipped = 0
    if hi == lo:  # a constant record is one long clipped run (a dead or saturated sensor)
        return ClippingReport(1, int(x.size), 1.0, min_run)
    for level in (hi, lo):
        at = np.concatenate(([False], x == level, [False]))
        edges = np.flatnonzero(np.diff(at.astype(np.int8)))
        lengths = edges[1::2] - edges[0::2]
        long_runs = lengths[lengths >= min_run]
        runs += int(long_runs.size)
        clipped += int(long_runs.sum())
    return ClippingReport(runs, clipped, clipped / x.size, min_run)


# ---------------------------------------------------------------------------- validation


def _validated_samples(samples: ArrayLike) -> NDArray[np.float64]:
    try:
        x = np.asarray(samples, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"samples must be numbers: {exc}") from exc
    if x.ndim != 1:
        raise InvalidInput(f"samples must be a 1-D array, got shape {x.shape}")
    if x.size < 2:
        raise InvalidInput(f"record has {x.size} samples; at least 2 are needed")
    if not np.all(np.isfinite(x)):
        bad = int(np.count_nonzero(~np.isfinite(x)))
        raise InvalidInput(f"record contains {bad} non-finite samples (NaN or inf)")
    return x.copy()


def _validated_rate(sample_rate_hz: float) -> float:
    try:
        fs = float(sample_rate_hz)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"sample rate must be a number of Hz, got {sample_rate_hz!r}") from exc
    if not (np.isfinite(fs) and fs > 0):
        raise InvalidInput(f"sample rate must be a positive number of Hz, got {sample_rate_hz!r}")
    return fs


def _check_min_periods(result: Preprocessed, min_periods: float) -> None:
    band = result.band_hz
    if band is None or min_periods <= 0:
        return
    needed_s = min_periods / band[0]
    if result.duration_s + TIME_TOLERANCE_S < needed_s:
        raise InvalidInput(
            f"window of {result.duration_s:g} s is too short: it must span at least {min_periods:g} periods "
            f"of the {band[0]:g} Hz low cut-off ({needed_s:g} s)"
        )
