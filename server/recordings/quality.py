"""Data-quality checks for parsed recordings: time base regularity, gaps, duplicates, clipping, flat runs, DC offset.

Pure NumPy, no I/O. The readers call :func:`analyse_time` to decide whether a time column
is uniform (then only the rate is kept) or irregular (then the timestamps are kept and the
recording is flagged), and :func:`assess_quality` to build the summary stored with the
recording.
"""

from __future__ import annotations

import numpy as np

from server.recordings.parsed import (
    ChannelQuality,
    Gap,
    ParsedChannel,
    QualitySummary,
    Rail,
    Segment,
    TimeQuality,
)

# The result types (Gap ... QualitySummary) live with the readers' types, being part of a
# ParsedRecording; importing them from here keeps working.

# Tunables (all dimensionless unless stated)
UNIFORM_RESIDUAL_FRACTION = 0.25  # timestamps within 1/4 sample of a uniform grid count as uniform
GAP_FACTOR = 1.5  # a step longer than 1.5 x the median step is a gap
CLIP_MIN_RUN = 3  # samples in a row exactly at the channel's max (or min) = clipped segment
# Rail hits seen in the sample histogram: single samples at a sensor's rail (+-8 g at 100 Hz on
# cobblestones) never make runs. An extreme value held by at least RAIL_MIN_SAMPLES samples and
# by RAIL_EXCESS times more samples than the average distinct value next to it (within
# RAIL_NEIGHBOUR_FRACTION of the range) is a rail.
RAIL_MIN_SAMPLES = 5
RAIL_EXCESS = 5.0
RAIL_NEIGHBOUR_FRACTION = 0.05
FLAT_MIN_RUN = 16  # samples in a row with the identical value = flat segment (stuck sensor, hold, padding)
FLAT_MIN_DURATION_S = 0.05  # ... and lasting at least this long [s]
DC_OFFSET_RATIO = 0.5  # |mean| / std above this flags a DC offset (e.g. gravity not removed)
MAX_LISTED = 20  # at most this many gaps / segments are listed individually
_BLOCK = 1 << 20  # samples per block in the blockwise checks


def summary_stats(samples: np.ndarray) -> dict[str, float]:
    """min, max, mean, std (population) and rms of (N,) finite samples, without overflow.

    Values are scaled by max |x| first, so even samples near 1e308 give finite results.
    """
    x = np.asarray(samples, dtype=np.float64)
    if x.size == 0:
        return {"min": 0.0, "max": 0.0, "mean": 0.0, "std": 0.0, "rms": 0.0}
    lo, hi = float(x.min()), float(x.max())
    scale = max(abs(lo), abs(hi))
    if scale == 0.0:
        return {"min": 0.0, "max": 0.0, "mean": 0.0, "std": 0.0, "rms": 0.0}
    y = x / scale
    mean_y = float(np.mean(y))
    return {
        "min": lo,
        "max": hi,
        "mean": mean_y * scale,
        "std": float(np.std(y)) * scale,
        "rms": float(np.sqrt(np.mean(y * y))) * scale,
    }


def uniform_time_quality(sample_rate_hz: float, start_s: float = 0.0) -> TimeQuality:
    dt = 1.0 / sample_rate_hz
    return TimeQuality(True, sample_rate_hz, start_s, dt, dt, dt, 0.0, 0.0, 0, (), 0)


def analyse_time(time_s: np.ndarray) -> TimeQuality:
    """Judge a time base.

    Parameters
    ----------
    time_s : (N,) float, seconds, non-decreasing, N >= 2 (readers reject decreasing time).

    Returns
    -------
    TimeQuality; ``uniform`` is True when there are no gaps, no duplicated timestamps and
    every timestamp lies within UNIFORM_RESIDUAL_FRACTION of a step from the uniform grid
    through the end points (printed timestamps rounded to ms at 256 Hz still count as uniform).
    ``sample_rate_hz`` is (N-1)/(t_last-t_first) when uniform, else 1/median step.
    """
    t = np.asarray(time_s, dtype=np.float64)
    n = t.size
    if n < 2:
        raise ValueError("need at least two timestamps")
    # Memory matters for long recordings: at most two N-sized temporaries (dt, positive steps).
    dt = np.diff(t)
    positive = dt[dt > 0]
    if positive.size == 0:
        raise ValueError("all timestamps are equal")
    k = positive.size // 2
    positive.partition(k)  # in place, no copy (np.median would copy)
    dt_median = float(positive[k]) if positive.size % 2 else float(0.5 * (positive[k] + positive[:k].max()))
    del positive
    n_dup = int(np.count_nonzero(dt == 0))
    gap_idx = np.flatnonzero(dt > GAP_FACTOR * dt_median)
    gaps = tuple(Gap(float(t[i]), float(dt[i])) for i in gap_idx[:MAX_LISTED])
    span = float(t[-1] - t[0])
    dt_mean = span / (n - 1)
    jitter_sq = 0.0
    for start in range(0, dt.size, _BLOCK):
        jitter_sq += float(np.sum((dt[start : start + _BLOCK] - dt_mean) ** 2))
    jitter_std = (jitter_sq / dt.size) ** 0.5
    residual_max = 0.0
    for start in range(0, n, _BLOCK):  # in blocks: no N-sized temporaries for long recordings
        idx = np.arange(start, min(start + _BLOCK, n))
        residual_max = max(residual_max, float(np.max(np.abs(t[idx] - (t[0] + dt_mean * idx)))))
    uniform = n_dup == 0 and gap_idx.size == 0 and residual_max <= UNIFORM_RESIDUAL_FRACTION * dt_mean
    rate = 1.0 / dt_mean if uniform else 1.0 / dt_median
    # Printed timestamps are rounded; when an integer rate lies within what that rounding
    # allows (span error <= 2 x residual), take it: "%.6f" times at 256 Hz give 255.99999 Hz.
    rate_tol = rate * 2.0 * max(residual_max, 1e-12 * span) / span
    if uniform and abs(rate - round(rate)) <= rate_tol:
        rate = float(round(rate))
    return TimeQuality(
        uniform=bool(uniform),
        sample_rate_hz=float(rate),
        start_s=float(t[0]),
        dt_median_s=dt_median,
        dt_min_s=float(dt.min()),
        dt_max_s=float(dt.max()),
        jitter_std_s=float(jitter_std),
        residual_max_s=residual_max,
        n_gaps=int(gap_idx.size),
        gaps=gaps,
        n_duplicate_timestamps=n_dup,
    )


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start indices and lengths of the runs of True in a boolean (N,) array."""
    padded = np.concatenate(([0], mask.astype(np.int8), [0]))
    edges = np.diff(padded)
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    return starts, ends - starts


def _time_at(channel: ParsedChannel, index: int) -> float:
    if channel.time_s is not None:
        return float(channel.time_s[index])
    return channel.start_s + index / channel.sample_rate_hz


def find_rails(x: np.ndarray) -> list[Rail]:
    """Rails of (N,) samples by the histogram: an excess of samples exactly at the max or the min."""
    if x.size < RAIL_MIN_SAMPLES * 2:
        return []
    hi, lo = float(x.max()), float(x.min())
    if not hi > lo:
        return []
    width = RAIL_NEIGHBOUR_FRACTION * (hi - lo)
    out = []
    for side, value in (("high", hi), ("low", lo)):
        count = int(np.count_nonzero(x == value))
        if count < RAIL_MIN_SAMPLES:
            continue
        near = x[(x != value) & (np.abs(x - value) <= width)]
        if near.size:
            distinct = np.unique(near).size
            neighbour = near.size / distinct
        else:
            neighbour = 0.0
        if count >= RAIL_EXCESS * max(neighbour, 1.0):
            out.append(Rail(side, value, count, float(neighbour)))
    return out


def _segments(channel: ParsedChannel) -> tuple[list[Segment], int, int]:
    x = channel.samples
    if x.size < 2:
        return [], 0, 0
    found: list[tuple[int, Segment]] = []
    clipped = 0
    hi, lo = float(x.max()), float(x.min())
    if hi > lo:
        for kind, value in (("clip_high", hi), ("clip_low", lo)):
            starts, lengths = _runs(x == value)
            keep = lengths >= CLIP_MIN_RUN
            clipped += int(lengths[keep].sum())
            found += [
                (int(s), Segment(kind, _time_at(channel, int(s)), int(n)))
                for s, n in zip(starts[keep], lengths[keep], strict=True)
            ]
    same = x[1:] == x[:-1]
    starts, lengths = _runs(same)
    lengths = lengths + 1  # k equal steps = k + 1 equal samples
    min_run = max(FLAT_MIN_RUN, int(np.ceil(FLAT_MIN_DURATION_S * channel.sample_rate_hz)))
    not_extreme = (x[starts] != hi) & (x[starts] != lo) if hi > lo else np.ones(starts.size, bool)
    keep = (lengths >= min_run) & not_extreme
    flat = int(lengths[keep].sum())
    found += [
        (int(s), Segment("flat", _time_at(channel, int(s)), int(n)))
        for s, n in zip(starts[keep], lengths[keep], strict=True)
    ]
    found.sort(key=lambda item: item[0])
    return [seg for _, seg in found[:MAX_LISTED]], clipped, flat


def channel_quality(channel: ParsedChannel, time_quality: TimeQuality | None = None) -> ChannelQuality:
    """Quality of one channel (samples in SI; ``time_quality`` may be shared between channels)."""
    if time_quality is None:
        time_quality = (
            analyse_time(channel.time_s)
            if channel.time_s is not None
            else uniform_time_quality(channel.sample_rate_hz, channel.start_s)
        )
    x = channel.samples
    stats = summary_stats(x)
    mean, std = stats["mean"], stats["std"]
    ratio = abs(mean) / std if std > 0 else (0.0 if mean == 0 else float("inf"))
    dup_rows = 0
    if channel.time_s is not None and x.size > 1:
        dup_rows = int(np.count_nonzero((np.diff(channel.time_s) == 0) & (x[1:] == x[:-1])))
    segments, clipped, flat = _segments(channel)
    rails = find_rails(x)
    if rails:
        # every sample on a rail is clipped; a side without a rail keeps its runs
        clipped = 0
        on_rail = {r.side: r.count for r in rails}
        for side, value in (("high", float(x.max())), ("low", float(x.min()))):
            if side in on_rail:
                clipped += on_rail[side]
            else:
                _, lengths = _runs(x == value)
                clipped += int(lengths[lengths >= CLIP_MIN_RUN].sum())
    flags: list[str] = []
    if not time_quality.uniform:
        flags.append("irregular_time")
    if time_quality.n_gaps:
        flags.append("gaps")
    if time_quality.n_duplicate_timestamps:
        flags.append("duplicate_timestamps")
    if dup_rows:
        flags.append("duplicate_rows")
    if clipped:
        flags.append("clipping")
    if flat:
        flags.append("flat_segments")
    if ratio > DC_OFFSET_RATIO:
        flags.append("dc_offset")
    if not channel.unit_known:
        flags.append("unknown_unit")
    return ChannelQuality(
        name=channel.name,
        unit_known=channel.unit_known,
        time=time_quality,
        n_duplicate_rows=dup_rows,
        clipped_samples=clipped,
        flat_samples=flat,
        segments=tuple(segments),
        mean=mean,
        std=std,
        dc_offset_ratio=float(min(ratio, 1e300)),
        flags=tuple(flags),
        rails=tuple(rails),
    )


def assess_quality(
    channels: list[ParsedChannel], notes: tuple[str, ...] = (), flags: tuple[str, ...] = ()
) -> QualitySummary:
    """Summary over all channels; channels sharing one time array are analysed once."""
    cache: dict[int, TimeQuality] = {}
    out = []
    for ch in channels:
        tq = None
        if ch.time_s is not None:
            key = id(ch.time_s)
            if key not in cache:
                cache[key] = analyse_time(ch.time_s)
            tq = cache[key]
        out.append(channel_quality(ch, tq))
    all_flags = tuple(dict.fromkeys([f for c in out for f in c.flags] + list(flags)))
    return QualitySummary(
        uniform=all(c.time.uniform for c in out), flags=all_flags, channels=tuple(out), notes=notes
    )
