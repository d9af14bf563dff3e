"""Rainflow counting of one load channel: a thin, validated front of rfcnt (BSD, C core).

Choices, all stated in `CountSettings` and reported with every count:

- ``method``: ``"astm"`` is the 3-point method of ASTM E1049-85 (a range that contains the
  start point is counted as a half cycle on the fly); ``"four-point"`` is the 4-point method
  of DIN 45667 / ISO 12110-2 (closed cycles only; what is left open is the residue).
- ``residue``: what to do with the open cycles left at the end: ``"half"`` counts each
  residue range as a half cycle (with ``astm`` that is ASTM E1049-85 exactly), ``"repeated"``
  counts the residue followed by itself (the signal taken as one block of a repeated test,
  DIN 45667), ``"full"`` counts each residue range as a full cycle (conservative),
  ``"none"`` ignores it.
- ``hysteresis``: reversals smaller than this (channel unit) are not turning points
  ("Rueckstellbreite"); default one class width. The first and last samples are always
  turning points.
- classes: the counting is classed, as DIN 45667 counts. ``class_count`` classes of
  ``class_width`` from ``class_offset`` (the lower edge of the first class). Default: 1000
  classes over the channel's span, placed so that the minimum and maximum sit on class
  centres; ranges are then resolved to 0.1 % of the span.

Ranges are from-to differences of class centres, in the channel's unit; counts are floats
(half cycles count 0.5).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np
import rfcnt
from numpy.typing import ArrayLike, NDArray

from roadlab_core.errors import InvalidInput

Method = Literal["astm", "four-point"]
Residue = Literal["half", "repeated", "full", "none"]
METHODS: tuple[str, ...] = ("astm", "four-point")
RESIDUES: tuple[str, ...] = ("half", "repeated", "full", "none")
DEFAULT_CLASS_COUNT = 1000  # classes over the span when neither width nor count is given [1]
MAX_CLASS_COUNT = 1024  # rfcnt's limit; the from-to matrix is class_count^2 floats (8 MB)

_RESIDUAL_METHOD = {
    "half": rfcnt.ResidualMethod.HALFCYCLES,
    "repeated": rfcnt.ResidualMethod.REPEATED,
    "full": rfcnt.ResidualMethod.FULLCYCLES,
    "none": rfcnt.ResidualMethod.NONE,
}


@dataclass(frozen=True)
class CountSettings:
    """How a channel is counted (see the module docstring). ``None`` means "derive from the data"."""

    method: Method = "astm"
    residue: Residue = "half"
    hysteresis: float | None = None  # channel unit; default one class width
    class_count: int | None = None
    class_width: float | None = None  # channel unit
    class_offset: float | None = None  # lower edge of the first class, channel unit

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise InvalidInput(f"rainflow method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.residue not in RESIDUES:
            raise InvalidInput(f"residue must be one of {', '.join(RESIDUES)}, got {self.residue!r}")
        if self.hysteresis is not None and not (math.isfinite(self.hysteresis) and self.hysteresis >= 0):
            raise InvalidInput(f"hysteresis must be a finite number >= 0, got {self.hysteresis!r}")
        if self.class_count is not None and not (2 <= self.class_count <= MAX_CLASS_COUNT):
            raise InvalidInput(f"class count must be 2..{MAX_CLASS_COUNT}, got {self.class_count!r}")
        if self.class_width is not None and not (math.isfinite(self.class_width) and self.class_width > 0):
            raise InvalidInput(f"class width must be a positive finite number, got {self.class_width!r}")
        if self.class_offset is not None and not math.isfinite(self.class_offset):
            raise InvalidInput(f"class offset must be finite, got {self.class_offset!r}")
        if self.class_offset is not None and self.class_width is None:
            raise InvalidInput("a class offset needs a class width")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class Classes:
    """The class grid actually used: ``class_count`` classes of ``width`` from ``offset`` (lower edge)."""

    count: int
    width: float
    offset: float

    def centres(self) -> NDArray[np.float64]:
        return np.asarray(self.offset + self.width * (np.arange(self.count) + 0.5), dtype=np.float64)


@dataclass(frozen=True)
class RainflowCount:
    """Result of counting one channel.

    Attributes
    ----------
    settings : the requested settings.
    classes : the class grid used.
    hysteresis : the hysteresis used, channel unit.
    ranges : (M,) float, the distinct cycle ranges that occur (class-centre differences), ascending.
    counts : (M,) float, cycles at each range (half cycles 0.5).
    from_to : (C, C) float, cycles from class i to class j (half cycles included as 0.5).
    residue : (R,) float, turning points left open by the counting (before the residue method).
    n_samples : samples counted.
    """

    settings: CountSettings
    classes: Classes
    hysteresis: float
    ranges: NDArray[np.float64]
    counts: NDArray[np.float64]
    from_to: NDArray[np.float64]
    residue: NDArray[np.float64]
    n_samples: int

    @property
    def cycles(self) -> float:
        """Number of cycles, half cycles counted as 0.5."""
        return float(self.counts.sum())

    def settings_dict(self) -> dict[str, Any]:
        """The settings as used (derived values filled in), for reports and JSON."""
        return {
            "method": self.settings.method,
            "residue": self.settings.residue,
            "hysteresis": self.hysteresis,
            "class_count": self.classes.count,
            "class_width": self.classes.width,
            "class_offset": self.classes.offset,
            "counting_library": f"rfcnt {rfcnt.__version__}",
        }


def validate_series(series: ArrayLike, name: str = "series") -> NDArray[np.float64]:
    """(N,) finite float64 copy of `series`, or InvalidInput saying what is wrong."""
    try:
        x = np.asarray(series, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"{name} is not numeric: {exc}") from None
    if x.ndim != 1:
        raise InvalidInput(f"{name} must be one-dimensional, got shape {x.shape}")
    if x.size < 2:
        raise InvalidInput(f"{name} needs at least 2 samples, got {x.size}")
    bad = np.flatnonzero(~np.isfinite(x))
    if bad.size:
        raise InvalidInput(f"{name} has a non-finite value at sample {int(bad[0])}")
    return np.ascontiguousarray(x)


def _classes(x: NDArray[np.float64], s: CountSettings) -> Classes:
    lo, hi = float(x.min()), float(x.max())
    span = hi - lo
    if not math.isfinite(span):
        raise InvalidInput(f"the load's span {lo:g} .. {hi:g} overflows float64")
    if s.class_width is not None:
        width = s.class_width
        offset = s.class_offset if s.class_offset is not None else lo - width / 2.0
        count = s.class_count if s.class_count is not None else int(math.floor((hi - offset) / width)) + 1
        if offset > lo or hi >= offset + count * width:
            raise InvalidInput(
                f"the classes {offset:g} .. {offset + count * width:g} do not cover the data {lo:g} .. {hi:g}"
            )
        if count > MAX_CLASS_COUNT:
            raise InvalidInput(
                f"class width {width:g} over the span {span:g} needs {count} classes, at most {MAX_CLASS_COUNT}"
            )
        return Classes(count, float(width), float(offset))
    count = s.class_count if s.class_count is not None else DEFAULT_CLASS_COUNT
    if span == 0.0:
        return Classes(count, 1.0, lo - 0.5)
    width = span / (count - 1)  # min and max on class centres
    return Classes(count, width, lo - width / 2.0)


def count_cycles(series: ArrayLike, settings: CountSettings | None = None) -> RainflowCount:
    """Rainflow-count one channel.

    Parameters
    ----------
    series : (N,) float, the load in its SI unit, N >= 2, finite.
    settings : method, residue, hysteresis and classes (default: ASTM, half cycles, 1000 classes).

    Raises
    ------
    InvalidInput naming the problem (non-finite sample, classes not covering the data, ...).
    """
    s = settings or CountSettings()
    x = validate_series(series)
    classes = _classes(x, s)
    hysteresis = classes.width if s.hysteresis is None else float(s.hysteresis)
    if float(np.ptp(x)) == 0.0:
        empty = np.zeros(0)
        return RainflowCount(
            s, classes, hysteresis, empty, empty, np.zeros((classes.count, classes.count)), x[:1], x.size
        )
    try:
        res = rfcnt.rfc(
            x,
            class_width=classes.width,
            class_count=classes.count,
            class_offset=classes.offset,
            hysteresis=hysteresis,
            residual_method=_RESIDUAL_METHOD[s.residue],
            spread_damage=rfcnt.SDMethod.NONE,
            use_ASTM=s.method == "astm",
            enforce_margin=True,
        )
    except (RuntimeError, ValueError) as exc:  # rfcnt reports range errors this way
        raise InvalidInput(f"rainflow counting failed: {exc}") from None
    rp = np.asarray(res["rp"], dtype=np.float64)
    keep = (rp[:, 1] > 0) & (rp[:, 0] > 0)
    return RainflowCount(
        settings=s,
        classes=classes,
        hysteresis=hysteresis,
        ranges=rp[keep, 0].copy(),
        counts=rp[keep, 1].copy(),
        from_to=np.asarray(res["rfm"], dtype=np.float64),
        residue=np.asarray(res["res_raw"], dtype=np.float64).ravel(),
        n_samples=int(x.size),
    )


@dataclass(frozen=True)
class Matrix:
    """A 2-D cycle histogram: ``counts[i, j]`` cycles in row bin i and column bin j (edges in channel units)."""

    row_edges: NDArray[np.float64]
    col_edges: NDArray[np.float64]
    counts: NDArray[np.float64]
    rows: str
    cols: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "rows": self.rows,
            "cols": self.cols,
            "row_edges": self.row_edges.tolist(),
            "col_edges": self.col_edges.tolist(),
            "counts": self.counts.tolist(),
        }


def _cycle_list(count: RainflowCount) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    i, j = np.nonzero(count.from_to)
    centres = count.classes.centres()
    return centres[i], centres[j], count.from_to[i, j]


def from_to_matrix(count: RainflowCount, bins: int = 32) -> Matrix:
    """From-to (Markov) matrix of the count in `bins` x `bins` equal bins over the class range."""
    if not 1 <= bins <= 512:
        raise InvalidInput(f"matrix bins must be 1..512, got {bins}")
    lo = count.classes.offset
    edges = np.linspace(lo, lo + count.classes.count * count.classes.width, bins + 1)
    f, t, n = _cycle_list(count)
    h, _, _ = np.histogram2d(f, t, bins=(edges, edges), weights=n)
    return Matrix(edges, edges.copy(), h, "from", "to")


def range_mean_matrix(count: RainflowCount, range_bins: int = 32, mean_bins: int = 32) -> Matrix:
    """Range-mean matrix: rows are cycle ranges 0 .. span, columns cycle means over the class range."""
    if not (1 <= range_bins <= 512 and 1 <= mean_bins <= 512):
        raise InvalidInput(f"matrix bins must be 1..512, got {range_bins} x {mean_bins}")
    lo = count.classes.offset
    hi = lo + count.classes.count * count.classes.width
    f, t, n = _cycle_list(count)
    r_edges = np.linspace(0.0, hi - lo, range_bins + 1)
    m_edges = np.linspace(lo, hi, mean_bins + 1)
    h, _, _ = np.histogram2d(np.abs(t - f), (f + t) / 2.0, bins=(r_edges, m_edges), weights=n)
    return Matrix(r_edges, m_edges, h, "range", "mean")
