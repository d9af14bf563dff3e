"""A displacement reference given as samples (e.g. a CSV t, x_front, x_rear), made smooth and differentiable.

The samples are fitted with a least-squares B-spline of degree 7 (C^6) on uniform knots
spaced 1 / (knots_per_band * bandwidth_hz). That is a smooth low-pass with analytic
derivatives: x, v, a and jerk are exact derivatives of one function, continuous everywhere,
and can be evaluated at any loop rate. With the defaults (bandwidth 25 Hz, 6 knots per
band, i.e. a knot every 6.7 ms) a band-limited signal (content <= 25 Hz) sampled at 1 kHz is
reproduced to about 1e-7 of its peak in x, 3e-6 in v, 3e-5 in a and 2e-4 in jerk away from
the ends, and about 10x worse in jerk within the first and last 50 ms
(tests/signal/test_reference_sampled.py measures this against an analytic signal). Content
above the bandwidth (noise) is attenuated, not differentiated into huge jerks: with 1 um white
position noise at 1 kHz the jerk stays within about 3 % of its peak, where a plain third
difference of the same samples is off by more than 50 %.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import BSpline
from scipy.linalg import LinAlgError, solveh_banded

from roadlab_core.errors import InvalidInput

SPLINE_DEGREE = 7
DEFAULT_BANDWIDTH_HZ = 25.0  # the rig's band (paper: 0-25 Hz)
DEFAULT_KNOTS_PER_BAND = 6.0  # knots per 1 / bandwidth: 6 keeps jerk errors ~1e-4 of peak
MIN_SAMPLES = 16

TIME_COLUMNS = ("t", "t_s", "time", "time_s")
FRONT_COLUMNS = ("x_front", "x_front_m", "front")
REAR_COLUMNS = ("x_rear", "x_rear_m", "rear")


def lsq_spline(t: NDArray[np.float64], x: NDArray[np.float64], knots: NDArray[np.float64], k: int) -> BSpline:
    """Least-squares B-spline of degree k through (t, x) on `knots`, in O(N k^2) time and O(N k) memory.

    The design matrix has k + 1 non-zeros per row, so its normal matrix is banded (half-bandwidth k)
    and positive definite when every knot span holds samples (checked by the caller): a banded
    Cholesky solve. scipy's make_lsq_spline (1.17) costs O(N^2) here: 40 s of samples at 1 kHz took
    2.4 s and a 2000 s table minutes (issue 15).
    """
    design = BSpline.design_matrix(t, knots, k).tocsc()
    normal = (design.T @ design).todia()
    n = design.shape[1]
    bands = np.zeros((k + 1, n))
    for offset, diagonal in zip(normal.offsets, normal.data, strict=True):
        if 0 <= offset <= k:  # dia stores diagonal d at columns d..n-1 of its row
            bands[k - offset, offset:] = diagonal[offset:]
    try:
        coefficients = solveh_banded(bands, design.T @ x, lower=False, check_finite=False)
    except LinAlgError:
        raise InvalidInput(
            "sampled displacement: the samples do not determine the spline (too sparse)"
        ) from None
    return BSpline(knots, coefficients, k, extrapolate=True)


@dataclass(frozen=True)
class SampledDisplacement:
    """Smooth displacement through samples x(t); evaluate with `displacement(t, order)`.

    t_s : (N,) s, strictly increasing sample times
    x_m : (N,) m, displacement samples
    bandwidth_hz : content kept [Hz]; knots every 1 / (knots_per_band * bandwidth_hz) s
    domain_s : (t_first, t_last), where the samples say something; evaluation outside it
        extends the end polynomials and is refused by the reference shaping
    """

    t_s: NDArray[np.float64]
    x_m: NDArray[np.float64]
    bandwidth_hz: float = DEFAULT_BANDWIDTH_HZ
    knots_per_band: float = DEFAULT_KNOTS_PER_BAND
    knot_spacing_s: float = field(init=False, compare=False)  # uniform knot spacing actually used [s]
    _spline: BSpline = field(init=False, repr=False, compare=False)
    _derivatives: tuple[BSpline, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=float)
        x = np.asarray(self.x_m, dtype=float)
        if t.ndim != 1 or x.shape != t.shape:
            raise InvalidInput("sampled displacement: t and x must be 1-D arrays of equal length")
        if t.size < MIN_SAMPLES:
            raise InvalidInput(f"sampled displacement: need at least {MIN_SAMPLES} samples, got {t.size}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
            raise InvalidInput("sampled displacement: t and x must be finite (no NaN or inf)")
        dt = np.diff(t)
        if np.any(dt <= 0):
            raise InvalidInput(
                f"sampled displacement: time must be strictly increasing (first bad row {int(np.argmax(dt <= 0)) + 1})"
            )
        if not (math.isfinite(self.bandwidth_hz) and self.bandwidth_hz > 0):
            raise InvalidInput(f"sampled displacement: bandwidth_hz must be > 0, got {self.bandwidth_hz!r}")
        if not (math.isfinite(self.knots_per_band) and self.knots_per_band >= 2):
            raise InvalidInput(
                f"sampled displacement: knots_per_band must be >= 2, got {self.knots_per_band!r}"
            )
        span = t[-1] - t[0]
        # Knot spacing from the band, but never finer than two mean sample spacings.
        h = max(1.0 / (self.knots_per_band * self.bandwidth_hz), 2.0 * span / (t.size - 1))
        n_spans = max(1, int(math.ceil(span / h)))
        h = span / n_spans
        if dt.max() > h:
            raise InvalidInput(
                f"sampled displacement: a gap of {dt.max():.4g} s between samples is longer than the "
                f"{h:.4g} s knot spacing (samples must be roughly uniform)"
            )
        k = SPLINE_DEGREE
        if n_spans + k > t.size:
            raise InvalidInput(f"sampled displacement: {t.size} samples are too few for {n_spans} knot spans")
        inner = t[0] + h * np.arange(n_spans + 1)
        inner[-1] = t[-1]
        knots = np.r_[np.full(k, t[0]), inner, np.full(k, t[-1])]
        spline = lsq_spline(t, x, knots, k)
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "x_m", x)
        object.__setattr__(self, "_spline", spline)
        object.__setattr__(self, "knot_spacing_s", float(h))
        object.__setattr__(self, "_derivatives", tuple(spline.derivative(n) for n in range(1, 5)))

    @property
    def domain_s(self) -> tuple[float, float]:
        return float(self.t_s[0]), float(self.t_s[-1])

    def displacement(self, t: ArrayLike, order: int = 0) -> NDArray[np.float64]:
        """d^order x / dt^order at times t (s): m, m/s, m/s^2, m/s^3, m/s^4 for order 0..4."""
        if not 0 <= order <= 4:
            raise ValueError("order must be 0..4")
        tt = np.asarray(t, dtype=float)
        spline = self._spline if order == 0 else self._derivatives[order - 1]
        return np.asarray(spline(tt, extrapolate=True), dtype=float)


@dataclass(frozen=True)
class DisplacementTable:
    """Front and rear displacement samples read from a file.

    t_s : (N,) s; x_m : (N, 2) m, columns front, rear
    """

    t_s: NDArray[np.float64]
    x_m: NDArray[np.float64]

    def sources(
        self, bandwidth_hz: float = DEFAULT_BANDWIDTH_HZ, knots_per_band: float = DEFAULT_KNOTS_PER_BAND
    ) -> tuple[SampledDisplacement, SampledDisplacement]:
        return tuple(  # type: ignore[return-value]
            SampledDisplacement(self.t_s, self.x_m[:, i], bandwidth_hz, knots_per_band) for i in range(2)
        )


def _pick(header: list[str], names: tuple[str, ...], what: str) -> int:
    lowered = [h.strip().lower() for h in header]
    for name in names:
        if name in lowered:
            return lowered.index(name)
    raise InvalidInput(
        f"displacement CSV: no {what} column (expected one of {', '.join(names)}; found {', '.join(header)})"
    )


def read_displacement_csv(data: bytes | str) -> DisplacementTable:
    """Parse a CSV with a header `t, x_front, x_rear` (seconds, metres; also t_s / x_front_m / x_rear_m).

    Delimiter comma, semicolon or tab; lines starting with '#' are comments. Raises InvalidInput with the
    row number for anything unreadable.
    """
    text = data.decode("utf-8-sig", errors="strict") if isinstance(data, bytes) else data
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if len(lines) < 2:
        raise InvalidInput("displacement CSV: need a header line and data rows")
    try:
        dialect = csv.Sniffer().sniff(lines[0], delimiters=",;\t")
        delimiter = dialect.delimiter
    except csv.Error:
        delimiter = ","
    rows = list(csv.reader(io.StringIO("\n".join(lines)), delimiter=delimiter))
    header = rows[0]
    cols = (
        _pick(header, TIME_COLUMNS, "time"),
        _pick(header, FRONT_COLUMNS, "x_front"),
        _pick(header, REAR_COLUMNS, "x_rear"),
    )
    values = np.empty((len(rows) - 1, 3))
    for r, row in enumerate(rows[1:], start=2):
        try:
            values[r - 2] = [float(row[c]) for c in cols]
        except (ValueError, IndexError):
            raise InvalidInput(
                f"displacement CSV: row {r} is not numeric in t, x_front, x_rear: {row!r}"
            ) from None
    if not np.all(np.isfinite(values)):
        bad = int(np.argmax(~np.all(np.isfinite(values), axis=1))) + 2
        raise InvalidInput(f"displacement CSV: row {bad} has a non-finite value")
    t = values[:, 0]
    if np.any(np.diff(t) <= 0):
        bad = int(np.argmax(np.diff(t) <= 0)) + 3
        raise InvalidInput(f"displacement CSV: time must be strictly increasing (row {bad})")
    return DisplacementTable(t_s=t, x_m=values[:, 1:3].copy())
