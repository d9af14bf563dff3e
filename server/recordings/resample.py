"""Uniform resampling of irregularly timed channels (linear interpolation, then polyphase for a rate change).

Method: duplicated timestamps keep their first sample; the channel is linearly interpolated
onto a uniform grid at its median native rate (no content above the native Nyquist is
invented; gaps are bridged by straight lines and stay flagged in the quality summary). If a
different target rate is asked for, the uniform signal is then changed in rate by
``scipy.signal.resample_poly`` (anti-aliasing FIR) with the ratio approximated by a fraction
with denominator <= 1000; the rate actually produced is reported.
"""

from __future__ import annotations

from dataclasses import replace
from fractions import Fraction

import numpy as np

from server.errors import BadInput
from server.recordings.parsed import ParsedChannel, ParsedRecording
from server.recordings.quality import QualitySummary, assess_quality

MAX_RATE_RATIO_DENOMINATOR = 1000


def resample_uniform(
    time_s: np.ndarray, samples: np.ndarray, rate_hz: float | None = None
) -> tuple[np.ndarray, float, float]:
    """Resample one channel onto a uniform grid.

    Parameters
    ----------
    time_s : (N,) float, seconds, non-decreasing.
    samples : (N,) float, any unit.
    rate_hz : target rate [Hz]; default the median native rate 1 / median(dt > 0).

    Returns
    -------
    (samples_uniform (M,) float64, sample_rate_hz actually produced, start_s)
    """
    t = np.asarray(time_s, dtype=np.float64)
    x = np.asarray(samples, dtype=np.float64)
    if t.shape != x.shape or t.ndim != 1:
        raise BadInput("time and samples must be 1-D arrays of equal length")
    keep = np.concatenate(([True], np.diff(t) > 0))
    t, x = t[keep], x[keep]
    if t.size < 2:
        raise BadInput("need at least two distinct timestamps to resample")
    native = 1.0 / float(np.median(np.diff(t)))
    if rate_hz is not None and not (np.isfinite(rate_hz) and rate_hz > 0):
        raise BadInput(f"resample rate must be positive, got {rate_hz!r}")
    n = int(np.floor((t[-1] - t[0]) * native + 1e-9)) + 1
    grid = t[0] + np.arange(n) / native
    y = np.interp(grid, t, x)
    if rate_hz is None or abs(rate_hz - native) <= 1e-9 * native:
        return y, native, float(t[0])
    from scipy.signal import resample_poly

    ratio = Fraction(rate_hz / native).limit_denominator(MAX_RATE_RATIO_DENOMINATOR)
    if ratio.numerator == 0:
        raise BadInput(f"resample rate {rate_hz} Hz is too low for a native rate of {native:.6g} Hz")
    z = resample_poly(y, ratio.numerator, ratio.denominator)
    return z, native * ratio.numerator / ratio.denominator, float(t[0])


def make_uniform(recording: ParsedRecording, rate_hz: float | None = None) -> ParsedRecording:
    """Copy of a recording whose irregular channels are resampled (uniform ones are left alone
    unless ``rate_hz`` asks for another rate). The quality summary keeps the original findings
    about the time base and adds the flag ``resampled``."""
    changed = False
    out: list[ParsedChannel] = []
    for ch in recording.channels:
        if ch.time_s is None and (rate_hz is None or abs(rate_hz - ch.sample_rate_hz) <= 1e-9 * rate_hz):
            out.append(ch)
            continue
        t = ch.time_s if ch.time_s is not None else ch.start_s + np.arange(ch.n_samples) / ch.sample_rate_hz
        y, rate, start = resample_uniform(t, ch.samples, rate_hz)
        out.append(replace(ch, samples=y, sample_rate_hz=rate, time_s=None, start_s=start))
        changed = True
    if not changed:
        return recording
    original = recording.quality or assess_quality(recording.channels)
    fresh = assess_quality(out)
    # Keep what was found in the original time base (irregularity, gaps, duplicates).
    quality = QualitySummary(
        uniform=True,
        flags=tuple(dict.fromkeys((*original.flags, "resampled"))),
        channels=fresh.channels,
        notes=(
            *original.notes,
            "irregular channels were resampled to a uniform grid (linear interpolation at the median native rate"
            + (f", then polyphase to {rate_hz:g} Hz" if rate_hz else "")
            + "); flags describe the original time base",
        ),
    )
    meta = dict(recording.metadata, resampled=True)
    meta["original_time_quality"] = [
        {
            "name": c.name,
            "uniform": c.time.uniform,
            "n_gaps": c.time.n_gaps,
            "jitter_std_s": c.time.jitter_std_s,
        }
        for c in original.channels
    ]
    return ParsedRecording(format=recording.format, channels=out, metadata=meta, quality=quality)
