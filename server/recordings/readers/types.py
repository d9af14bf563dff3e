"""Result types of the recording readers: ParsedChannel and ParsedRecording (frozen, SI units)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from server.recordings.quality import QualitySummary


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
