"""Result types of the recording readers: ParsedChannel and ParsedRecording (frozen, SI units),
and the quality summary a ParsedRecording carries (computed by `server.recordings.quality`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class ParsedChannel:
    """One channel of a parsed file, converted to SI.

    Attributes
    ----------
    name : channel name as in the file (CSV: header without the unit part).
    unit : SI unit after conversion (``"m/s^2"`` for a channel recorded in g); the
        original text when the unit is unknown.
    original_unit : the unit text found in the file ("" if none).
    unit_known : False when the unit was not recognised (values kept unchanged).
    sample_rate_hz : exact rate for uniform channels; 1/median step for irregular ones.
    samples : (N,) float64, SI.
    time_s : None if uniform; else (N,) float64 seconds, the file's own timestamps
        (unix epochs are shifted to start at 0; the epoch is in the recording metadata).
    start_s : time of the first sample [s] (0 when the file gives no time origin).
    header_stats : statistics the file itself states (RPC III ``NCODE_STAT1``), SI units.
    """

    name: str
    unit: str
    original_unit: str
    unit_known: bool
    sample_rate_hz: float
    samples: np.ndarray
    time_s: np.ndarray | None = None
    start_s: float = 0.0
    header_stats: dict[str, float] | None = None

    @property
    def n_samples(self) -> int:
        return int(self.samples.size)

    @property
    def duration_s(self) -> float:
        if self.time_s is not None and self.time_s.size:
            return float(self.time_s[-1] - self.time_s[0])
        return max(self.samples.size - 1, 0) / self.sample_rate_hz


@dataclass(frozen=True)
class ParsedRecording:
    """A whole parsed file: ``format`` is one of ``csv``, ``rpc3``, ``mdf4``, ``mat``."""

    format: str
    channels: list[ParsedChannel]
    metadata: dict[str, Any] = field(default_factory=dict)
    quality: QualitySummary | None = None

    def channel(self, name: str) -> ParsedChannel:
        for ch in self.channels:
            if ch.name == name:
                return ch
        raise KeyError(name)


@dataclass(frozen=True)
class Gap:
    """A step in the timestamps longer than GAP_FACTOR x the median step."""

    start_s: float
    duration_s: float


@dataclass(frozen=True)
class Segment:
    """A run of samples: ``kind`` is ``clip_high``, ``clip_low`` or ``flat``."""

    kind: str
    start_s: float
    n_samples: int


@dataclass(frozen=True)
class Rail:
    """An extreme value held by far more samples than its neighbours: the sensor's or DAQ's limit.

    ``side`` is ``high`` or ``low``; ``value`` in the channel's SI unit; ``count`` samples sit on it;
    ``neighbour_mean`` is the average count of the other distinct values near it."""

    side: str
    value: float
    count: int
    neighbour_mean: float


@dataclass(frozen=True)
class TimeQuality:
    """Regularity of one time base.

    ``residual_max_s`` is the largest distance of a timestamp from the uniform grid through
    the first and last timestamp; ``jitter_std_s`` the standard deviation of the steps.
    For a channel given only by a sample rate everything is exact (``uniform=True``, zeros).
    """

    uniform: bool
    sample_rate_hz: float
    start_s: float
    dt_median_s: float
    dt_min_s: float
    dt_max_s: float
    jitter_std_s: float
    residual_max_s: float
    n_gaps: int
    gaps: tuple[Gap, ...]
    n_duplicate_timestamps: int


@dataclass(frozen=True)
class ChannelQuality:
    name: str
    unit_known: bool
    time: TimeQuality
    n_duplicate_rows: int
    clipped_samples: int
    flat_samples: int
    segments: tuple[Segment, ...]
    mean: float
    std: float
    dc_offset_ratio: float
    flags: tuple[str, ...]
    rails: tuple[Rail, ...] = ()


@dataclass(frozen=True)
class QualitySummary:
    """What is wrong (or fine) with a recording. ``flags`` is the union of the channel flags.

    Flags: ``irregular_time``, ``gaps``, ``duplicate_timestamps``, ``duplicate_rows``,
    ``clipping``, ``flat_segments``, ``dc_offset``, ``unknown_unit``, ``resampled``,
    ``padding_stripped``.
    """

    uniform: bool
    flags: tuple[str, ...]
    channels: tuple[ChannelQuality, ...]
    notes: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def with_extra(self, *, flags: tuple[str, ...] = (), notes: tuple[str, ...] = ()) -> QualitySummary:
        merged = tuple(dict.fromkeys(self.flags + flags))
        return QualitySummary(
            uniform=self.uniform, flags=merged, channels=self.channels, notes=self.notes + notes
        )
