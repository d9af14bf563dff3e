"""Rig-safe front/rear displacement references: mid-stroke, scaling, limit checks, C^3 fades, sampling.

A reference follows two *sources* (anything with `displacement(t, order)` for order 0..3:
`HarmonicSeries`, the segmented harmonic model, `SampledDisplacement`). For actuator i
(0 front, 1 rear) at reference time tau in [0, D]:

    y_i(tau) = source_i.displacement(t_begin + tau - delay_i)          (delay_rear = wheelbase / speed)
    q_i(tau) = g(tau) * (y_i(tau) - mean_i)                            (g: fade-in * fade-out, C^3)
    x_i(tau) = mid_stroke + scale * q_i(tau)

v, a and jerk follow by the product (Leibniz) rule from the sources' analytic derivatives
and the ramp's, so all four signals are exact derivatives of one another and continuous.
g and its first three derivatives vanish at tau = 0 and tau = D: a run starts and ends at
mid-stroke at rest, and outside [0, D] the reference holds mid-stroke exactly.

Everything after the sources is linear in `scale`, so the limits (stroke with margin,
velocity, acceleration) give upper bounds on the scale. Peaks are taken on a dense grid
(default 2 kHz) plus a Taylor bound for what lies between grid points (|f''| dt^2 / 8 at an
interior extremum), so the continuous reference, sampled at any rate, stays within them.
A reference that would exceed a limit is scaled down only where the options allow it;
otherwise it is refused with `InvalidInput` naming the limit, the value and the remedy.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from roadlab_core.errors import InvalidInput
from roadlab_core.loop_rate import LOOP_RATE_HZ
from roadlab_core.signal.envelope import RigEnvelope
from roadlab_core.signal.harmonic import HarmonicSeries
from roadlab_core.signal.sampled_displacement import DEFAULT_BANDWIDTH_HZ
from roadlab_core.signal.segmented import SegmentedHarmonicModel
from roadlab_core.signal.smoothstep import smoothstep
from roadlab_core.signal.source_eval import grid_derivatives, product_rule, source_derivatives
from roadlab_core.wire.reference_samples import ReferenceSamples

ACTUATORS = ("front", "rear")
DEFAULT_FADE_S = 1.0  # fade-in and fade-out duration [s]
DEFAULT_CHECK_RATE_HZ = 2000.0  # grid on which limits are checked [Hz]
MIN_SAMPLE_RATE_HZ = 1.0  # slower "loop rates" make no sense for a rig [Hz]
MAX_SAMPLE_RATE_HZ = 100_000.0
MAX_DURATION_S = 3600.0  # longest reference [s]; durability campaigns repeat shorter ones
_CHUNK = 16_384  # evaluation chunk (bounds memory for harmonic sums: chunk x K)
_SCALE_SAFETY = 1.0 - 1e-9  # scaling to a limit lands just inside it
_GRID_POINTS_PER_PERIOD = 40  # the check grid resolves the fastest content this finely
MAX_CHECK_RATE_HZ = 50_000.0


@runtime_checkable
class DisplacementSource(Protocol):
    """Anything giving d^order x / dt^order [m, m/s, m/s^2, m/s^3] at times t [s], order 0..3."""

    def displacement(self, t: ArrayLike, order: int = 0) -> NDArray[np.float64]: ...


@dataclass(frozen=True)
class ActuatorSource:
    """What one actuator follows: `source` evaluated at (t - delay_s), trusted on `domain_s`.

    domain_s : (t_lo, t_hi) in source time where the source represents data (a fit window,
        the span of samples); None = everywhere. Defaults to `source.domain_s` if it has one.
    """

    source: DisplacementSource
    delay_s: float = 0.0
    domain_s: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if not math.isfinite(self.delay_s):
            raise InvalidInput(f"delay_s must be finite, got {self.delay_s!r}")
        if self.domain_s is None and getattr(self.source, "domain_s", None) is not None:
            lo, hi = self.source.domain_s  # type: ignore[attr-defined]
            object.__setattr__(self, "domain_s", (float(lo), float(hi)))

    def window_s(self) -> tuple[float, float] | None:
        """Front-source times at which this actuator's source stays inside its domain."""
        if self.domain_s is None:
            return None
        return self.domain_s[0] + self.delay_s, self.domain_s[1] + self.delay_s


def delayed_pair(
    source: DisplacementSource, delay_s: float, domain_s: tuple[float, float] | None = None
) -> tuple[ActuatorSource, ActuatorSource]:
    """Front follows `source`; rear follows the same source `delay_s` later (paper: 100 ms)."""
    if not (math.isfinite(delay_s) and delay_s >= 0):
        raise InvalidInput(f"rear delay must be >= 0 s, got {delay_s!r}")
    return ActuatorSource(source, 0.0, domain_s), ActuatorSource(source, delay_s, domain_s)


def channel_pair(
    front: DisplacementSource,
    rear: DisplacementSource,
    front_domain_s: tuple[float, float] | None = None,
    rear_domain_s: tuple[float, float] | None = None,
) -> tuple[ActuatorSource, ActuatorSource]:
    """Front and rear from two channels on a common time base (no extra delay)."""
    return ActuatorSource(front, 0.0, front_domain_s), ActuatorSource(rear, 0.0, rear_domain_s)


@dataclass(frozen=True)
class ShapingOptions:
    """How to make a reference rig-safe.

    scale : amplitude factor applied before the limits [1] (ignored when target_peak_m is set)
    target_peak_m : scale so the larger peak |x - mid| of the two actuators is this [m]
    scale_to_fit : scale down to fit the stroke (with margin) instead of refusing
    scale_to_velocity : scale down to the velocity limit instead of refusing
    scale_to_acceleration : scale down to the acceleration limit instead of refusing
    fade_s : fade-in and fade-out duration [s], > 0
    start_s, end_s : window in front-source time [s]; default: all the sources' domains allow
    check_rate_hz : grid for the limit checks [Hz]; raised to 40 points per period of the
        sources' fastest content where that is known (harmonic frequencies, spline knots)
    """

    scale: float = 1.0
    target_peak_m: float | None = None
    scale_to_fit: bool = False
    scale_to_velocity: bool = False
    scale_to_acceleration: bool = False
    fade_s: float = DEFAULT_FADE_S
    start_s: float | None = None
    end_s: float | None = None
    check_rate_hz: float = DEFAULT_CHECK_RATE_HZ

    def __post_init__(self) -> None:
        if not (math.isfinite(self.scale) and self.scale > 0):
            raise InvalidInput(f"scale must be > 0, got {self.scale!r}")
        if self.target_peak_m is not None and not (
            math.isfinite(self.target_peak_m) and self.target_peak_m > 0
        ):
            raise InvalidInput(f"target_peak_m must be > 0 m, got {self.target_peak_m!r}")
        if not (math.isfinite(self.fade_s) and self.fade_s > 0):
            raise InvalidInput(f"fade_s must be > 0 s (a run must fade in and out), got {self.fade_s!r}")
        if not (math.isfinite(self.check_rate_hz) and 100.0 <= self.check_rate_hz <= MAX_SAMPLE_RATE_HZ):
            raise InvalidInput(
                f"check_rate_hz must be in [100, {MAX_SAMPLE_RATE_HZ:g}] Hz, got {self.check_rate_hz!r}"
            )
        for name in ("start_s", "end_s"):
            v = getattr(self, name)
            if v is not None and not math.isfinite(v):
                raise InvalidInput(f"{name} must be finite, got {v!r}")


@dataclass(frozen=True)
class ReferenceUsage:
    """How much of the rig envelope a reference uses. Per-actuator values are (front, rear)."""

    duration_s: float
    fade_s: float
    scale: float
    scale_limited_by: str | None  # None | "target_peak" | "stroke" | "velocity" | "acceleration"
    rear_delay_s: float  # rear delay relative to the front [s]
    stroke_m: float
    margin_m: float
    mid_stroke_m: float
    x_min_m: tuple[float, float]
    x_max_m: tuple[float, float]
    excursion_m: tuple[float, float]  # peak |x - mid|
    excursion_available_m: float  # min(mid - x_min_allowed, x_max_allowed - mid) [m]
    excursion_pct: float  # stroke used: largest of (x_max - mid) / (x_max_allowed - mid), same below mid [%]
    peak_velocity_m_s: tuple[float, float]
    max_velocity_m_s: float
    velocity_pct: float
    peak_acceleration_m_s2: tuple[float, float]
    max_acceleration_m_s2: float
    acceleration_pct: float
    peak_jerk_m_s3: tuple[float, float]
    check_rate_hz: float
    warnings: tuple[str, ...] = ()  # accepted, but probably not what was meant (e.g. scale 1e-9)

    def to_dict(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ReferenceUsage:
        return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()})  # type: ignore[arg-type]


# ---- ramps ------------------------------------------------------------------


def smooth_ramp(s: ArrayLike) -> NDArray[np.float64]:
    """(4, N): the C^3 smoothstep S(s) (0 at s <= 0, 1 at s >= 1) and dS/ds, d2S/ds2, d3S/ds3;
    the same ramp the safety runtime fades with (1 - S there)."""
    u = np.asarray(s, dtype=float)
    return np.stack([smoothstep(u, m) for m in range(4)])


def fade_envelope(tau: ArrayLike, duration_s: float, fade_s: float) -> NDArray[np.float64]:
    """(4, N): g(tau) = S(tau / F) * S((D - tau) / F) and its first three derivatives in tau (1/s^n).

    g = 0 (with all derivatives) outside [0, D]; g = 1 between the fades.
    """
    tt = np.asarray(tau, dtype=float)
    powers = (1.0 / fade_s) ** np.arange(4)
    g_in = smooth_ramp(tt / fade_s) * powers[:, None]
    g_out = smooth_ramp((duration_s - tt) / fade_s) * (powers * (-1.0) ** np.arange(4))[:, None]
    return product_rule(g_in, g_out)


# ---- the shaped reference ------------------------------------------------------------------------


@dataclass(frozen=True)
class ShapedReference:
    """A rig-safe reference; deterministic from its sources and these stored parameters.

    t_begin_s : front-source time at reference time 0 [s]
    duration_s : D, from the start of the fade-in to the end of the fade-out [s]
    offset_m : (2,) mean removed from each actuator's source [m]
    scale : amplitude factor applied [1]
    usage : the envelope usage found when it was shaped (None if rebuilt without it)
    """

    front: ActuatorSource
    rear: ActuatorSource
    envelope: RigEnvelope
    t_begin_s: float
    duration_s: float
    offset_m: tuple[float, float]
    scale: float
    fade_s: float
    usage: ReferenceUsage | None = field(default=None, compare=False)

    @property
    def actuators(self) -> tuple[ActuatorSource, ActuatorSource]:
        return self.front, self.rear

    def evaluate(self, tau: ArrayLike) -> NDArray[np.float64]:
        """(4, N, 2): x [m], v [m/s], a [m/s^2], jerk [m/s^3] per actuator at reference times tau [s]."""
        tt = np.atleast_1d(np.asarray(tau, dtype=float))
        out = np.empty((4, tt.size, 2))
        for lo in range(0, tt.size, _CHUNK):
            sl = slice(lo, lo + _CHUNK)
            out[:, sl, :] = self.scale * self._shaped_deviation(tt[sl])
        out[0] += self.envelope.mid_stroke_m
        return out

    def _shaped_deviation(self, tau: NDArray[np.float64]) -> NDArray[np.float64]:
        """(4, n, 2): q = g * (y - mean) and derivatives at scale 1, at any times tau."""
        inside = np.clip(tau, 0.0, self.duration_s)  # g = 0 outside: keep the sources in their windows
        ys = [source_derivatives(a.source, self.t_begin_s + inside - a.delay_s) for a in self.actuators]
        return self._apply_fade(tau, ys)

    def _grid_deviation(self, dt_s: float, k0: int, n: int) -> NDArray[np.float64]:
        """(4, n, 2): as `_shaped_deviation` at tau_k = k dt_s, k = k0 .. k0 + n - 1 (fast, chunk-invariant)."""
        tau = np.asarray(np.arange(k0, k0 + n) * dt_s, dtype=np.float64)
        ys = []
        for a in self.actuators:
            if isinstance(a.source, HarmonicSeries | SegmentedHarmonicModel):
                ys.append(grid_derivatives(a.source, self.t_begin_s - a.delay_s, dt_s, k0, n))
            else:
                ys.append(
                    source_derivatives(
                        a.source, self.t_begin_s + np.clip(tau, 0.0, self.duration_s) - a.delay_s
                    )
                )
        return self._apply_fade(tau, ys)

    def _apply_fade(self, tau: NDArray[np.float64], ys: list[NDArray[np.float64]]) -> NDArray[np.float64]:
        g = fade_envelope(tau, self.duration_s, self.fade_s)
        q = np.empty((4, tau.size, 2))
        for i, y in enumerate(ys):
            y[0] -= self.offset_m[i]
            q[:, :, i] = product_rule(g, y)
        return q

    def sample(
        self, rate_hz: float = LOOP_RATE_HZ, start_s: float | None = None, end_s: float | None = None
    ) -> ReferenceSamples:
        """Samples at t_k = k / rate_hz, from start_s (default 0) to end_s (default: the first tick at or
        after D, so the last sample is at mid-stroke at rest). Chunks with the same rate line up exactly.
        """
        if not (math.isfinite(rate_hz) and MIN_SAMPLE_RATE_HZ <= rate_hz <= MAX_SAMPLE_RATE_HZ):
            raise InvalidInput(
                f"rate must be in [{MIN_SAMPLE_RATE_HZ:g}, {MAX_SAMPLE_RATE_HZ:g}] Hz, got {rate_hz!r}"
            )
        last = math.ceil(self.duration_s * rate_hz - 1e-9)
        horizon = self.duration_s + 1.0  # clamp far-off bounds before scaling them to tick numbers
        if start_s is not None:
            start_s = min(max(float(start_s), 0.0), horizon)
        if end_s is not None:
            end_s = min(max(float(end_s), -1.0), horizon)
        k0 = 0 if start_s is None else math.ceil(start_s * rate_hz - 1e-9)
        k1 = last if end_s is None else math.floor(end_s * rate_hz + 1e-9)
        k0, k1 = max(k0, 0), min(k1, last)
        if k1 < k0:
            raise InvalidInput(
                f"no samples between start {start_s!r} s and end {end_s!r} s (reference lasts {self.duration_s:.6g} s)"
            )
        dt = 1.0 / rate_hz
        n = k1 - k0 + 1
        out = np.empty((4, n, 2))
        for lo in range(0, n, _CHUNK):
            m = min(_CHUNK, n - lo)
            out[:, lo : lo + m, :] = self.scale * self._grid_deviation(dt, k0 + lo, m)
        out[0] += self.envelope.mid_stroke_m
        t = np.asarray(np.arange(k0, k1 + 1) * dt, dtype=np.float64)
        return ReferenceSamples(t_s=t, x_m=out[0], v_m_s=out[1], a_m_s2=out[2], j_m_s3=out[3])

    def parameters(self) -> dict[str, Any]:
        """What to store (with the sources and the envelope) to rebuild exactly this reference."""
        return {
            "t_begin_s": self.t_begin_s,
            "duration_s": self.duration_s,
            "offset_m": list(self.offset_m),
            "scale": self.scale,
            "fade_s": self.fade_s,
            "delay_s": [self.front.delay_s, self.rear.delay_s],
        }

    @classmethod
    def rebuild(
        cls,
        front: ActuatorSource,
        rear: ActuatorSource,
        envelope: RigEnvelope,
        parameters: dict[str, Any],
        usage: ReferenceUsage | None = None,
    ) -> ShapedReference:
        """The inverse of `parameters()` (the actuators' delays come from `front`/`rear`)."""
        return cls(
            front=front,
            rear=rear,
            envelope=envelope,
            t_begin_s=float(parameters["t_begin_s"]),
            duration_s=float(parameters["duration_s"]),
            offset_m=(float(parameters["offset_m"][0]), float(parameters["offset_m"][1])),
            scale=float(parameters["scale"]),
            fade_s=float(parameters["fade_s"]),
            usage=usage,
        )


# ---- shaping ---------------------------------------------------------------------------------------


def _content_hz(source: object) -> float:
    """Fastest content of a source [Hz] where it is known, else 0."""
    if isinstance(source, HarmonicSeries):
        return float(source.frequencies_hz.max()) if source.k else 0.0
    if isinstance(source, SegmentedHarmonicModel):
        return max(_content_hz(s) for s in source.segments)
    spacing = getattr(source, "knot_spacing_s", None)
    return 1.0 / spacing if spacing else 0.0  # a spline cannot wiggle faster than its knots


def _check_rate(front: ActuatorSource, rear: ActuatorSource, requested_hz: float) -> float:
    fastest = max(_content_hz(front.source), _content_hz(rear.source))
    return min(max(requested_hz, _GRID_POINTS_PER_PERIOD * fastest), MAX_CHECK_RATE_HZ)


def _window(front: ActuatorSource, rear: ActuatorSource, options: ShapingOptions) -> tuple[float, float]:
    lo, hi = -math.inf, math.inf
    for act in (front, rear):
        w = act.window_s()
        if w is not None:
            lo, hi = max(lo, w[0]), min(hi, w[1])
    start = lo if options.start_s is None else options.start_s
    end = hi if options.end_s is None else options.end_s
    if not (math.isfinite(start) and math.isfinite(end)):
        raise InvalidInput(
            "the reference needs a window: give start_s and end_s (the sources have no domain)"
        )
    tol = 1e-9
    if start < lo - tol or end > hi + tol:
        raise InvalidInput(
            f"window [{start:.6g}, {end:.6g}] s lies outside what the sources cover with the rear delay: "
            f"[{lo:.6g}, {hi:.6g}] s"
        )
    if end - start > MAX_DURATION_S:
        raise InvalidInput(
            f"the reference window is {end - start:.6g} s, longer than the {MAX_DURATION_S:g} s maximum; "
            "use a shorter window (campaigns repeat references)"
        )
    if end - start < 2 * options.fade_s:
        raise InvalidInput(
            f"the reference window is {end - start:.6g} s, shorter than fade-in plus fade-out "
            f"(2 x {options.fade_s:g} s); shorten the fades or use a longer window"
        )
    return start, end


@dataclass(frozen=True)
class _Peaks:
    """Peaks of q (scale 1) on the grid with the between-sample Taylor bound added (per actuator)."""

    q_hi: NDArray[np.float64]  # (2,) max q + bound
    q_lo: NDArray[np.float64]  # (2,) min q - bound
    abs_peak: NDArray[np.float64]  # (4, 2) max |q^(n)| (+ bound for n < 3)


def _grid_peaks(ref: ShapedReference, rate_hz: float) -> _Peaks:
    n = max(2, math.ceil(ref.duration_s * rate_hz) + 1)
    dt = ref.duration_s / (n - 1)
    hi = np.full(2, -np.inf)
    lo = np.full(2, np.inf)
    peak = np.zeros((4, 2))
    snap = np.zeros(2)  # max |d jerk / dt|, from differences of the grid jerk
    prev_j: NDArray[np.float64] | None = None
    for start in range(0, n, _CHUNK):
        q = ref._grid_deviation(dt, start, min(_CHUNK, n - start))
        hi = np.maximum(hi, q[0].max(axis=0))
        lo = np.minimum(lo, q[0].min(axis=0))
        peak = np.maximum(peak, np.abs(q).max(axis=1))
        j = q[3] if prev_j is None else np.vstack([prev_j, q[3]])
        if j.shape[0] > 1:
            snap = np.maximum(snap, np.abs(np.diff(j, axis=0)).max(axis=0) / dt)
        prev_j = q[3][-1:]
    if not (np.all(np.isfinite(peak)) and np.all(np.isfinite(hi))):
        raise InvalidInput("the reference is not finite in its window")
    # Between grid points an extremum exceeds the nearest sample by at most max|f''| dt^2 / 8.
    # f'' of x, v, a is a, jerk, snap; the snap estimate is doubled for safety.
    c = dt**2 / 8.0
    bound = np.stack([peak[2] * c, peak[3] * c, 2.0 * snap * c, np.zeros(2)])
    return _Peaks(q_hi=hi + bound[0], q_lo=lo - bound[0], abs_peak=peak + bound)


def _mean_offsets(
    front: ActuatorSource, rear: ActuatorSource, t_begin: float, duration: float, rate_hz: float
) -> tuple[float, float]:
    """Mean of each actuator's source over the window (exact for a harmonic series, trapezoids otherwise)."""
    n = max(2, math.ceil(duration * rate_hz) + 1)
    dt = duration / (n - 1)
    means = []
    for act in (front, rear):
        if isinstance(act.source, HarmonicSeries):
            means.append(_harmonic_mean(act.source, t_begin - act.delay_s, t_begin - act.delay_s + duration))
            continue
        total, prev = 0.0, None
        for lo in range(0, n, _CHUNK):
            m = min(_CHUNK, n - lo)
            if isinstance(act.source, SegmentedHarmonicModel):
                y = grid_derivatives(act.source, t_begin - act.delay_s, dt, lo, m)[0]
            else:
                y = _order0(
                    act.source,
                    np.asarray(t_begin - act.delay_s + np.arange(lo, lo + m) * dt, dtype=np.float64),
                )
            seg = y if prev is None else np.r_[prev, y]
            total += float(np.sum(seg[1:] + seg[:-1]) * dt / 2.0)
            prev = y[-1:]
        means.append(total / duration)
    return means[0], means[1]


def _harmonic_mean(series: HarmonicSeries, a: float, b: float) -> float:
    """Exact mean of the series' displacement over [a, b] (s): each harmonic integrates to a harmonic."""
    if series.k == 0:
        return 0.0
    w = 2.0 * np.pi * series.frequencies_hz
    pa, pb = w * (a - series.t0_s), w * (b - series.t0_s)
    int_cos = (np.sin(pb) - np.sin(pa)) / w
    int_sin = (np.cos(pa) - np.cos(pb)) / w
    return float(-(series.cos @ (int_cos / w**2) + series.sin @ (int_sin / w**2)) / (b - a))


def _order0(source: DisplacementSource, t: NDArray[np.float64]) -> NDArray[np.float64]:
    y = np.asarray(source.displacement(t, 0), dtype=float).reshape(t.shape)
    if not np.all(np.isfinite(y)):
        raise InvalidInput("the displacement source gives non-finite values in the reference window")
    return y


def _fmt(v: float) -> str:
    return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"


def shape_reference(
    front: ActuatorSource,
    rear: ActuatorSource,
    envelope: RigEnvelope | None = None,
    options: ShapingOptions | None = None,
) -> ShapedReference:
    """Make a rig-safe reference from the front and rear sources, or refuse with the reason (InvalidInput).

    See the module docstring for the construction; `options` decides what may be scaled.
    """
    env = envelope or RigEnvelope()
    opt = options or ShapingOptions()
    start, end = _window(front, rear, opt)
    duration = end - start
    rate = _check_rate(front, rear, opt.check_rate_hz)
    offsets = _mean_offsets(front, rear, start, duration, rate)
    unit = ShapedReference(front, rear, env, start, duration, offsets, 1.0, opt.fade_s)
    peaks = _grid_peaks(unit, rate)

    mid = env.mid_stroke_m
    q_hi, q_lo = float(peaks.q_hi.max()), float(peaks.q_lo.min())
    excursion = max(q_hi, -q_lo, 0.0)
    limits: dict[str, float] = {
        "stroke": min(
            (env.x_max_m - mid) / q_hi if q_hi > 0 else math.inf,
            (mid - env.x_min_m) / -q_lo if q_lo < 0 else math.inf,
        ),
        "velocity": env.max_velocity_m_s / peaks.abs_peak[1].max()
        if peaks.abs_peak[1].max() > 0
        else math.inf,
        "acceleration": (
            env.max_acceleration_m_s2 / peaks.abs_peak[2].max() if peaks.abs_peak[2].max() > 0 else math.inf
        ),
    }
    allowed = {
        "stroke": opt.scale_to_fit,
        "velocity": opt.scale_to_velocity,
        "acceleration": opt.scale_to_acceleration,
    }

    limited_by: str | None = None
    if opt.target_peak_m is not None:
        if excursion <= 0:
            raise InvalidInput("the reference is flat: it cannot be scaled to a target peak")
        scale = opt.target_peak_m / excursion
        limited_by = "target_peak"
    else:
        scale = opt.scale

    # Scale down first to every limit that may scale (the tightest wins), then refuse only
    # what still does not fit: velocity scaling alone may bring the stroke within limits too.
    for name, s_max in sorted(limits.items(), key=lambda item: item[1], reverse=True):
        if allowed[name] and scale > s_max:
            scale = s_max * _SCALE_SAFETY
            limited_by = name
    refusals = [_refusal(name, scale, peaks, env) for name, s_max in limits.items() if scale > s_max]
    if refusals:
        raise InvalidInput("; ".join(refusals))

    scale = float(scale)
    shaped = ShapedReference(front, rear, env, start, duration, offsets, scale, opt.fade_s)
    usage = _usage(shaped, peaks, limited_by, rate)
    return ShapedReference(front, rear, env, start, duration, offsets, scale, opt.fade_s, usage)


def _refusal(name: str, scale: float, peaks: _Peaks, env: RigEnvelope) -> str:
    mid = env.mid_stroke_m
    if name == "stroke":
        i_hi, i_lo = int(np.argmax(peaks.q_hi)), int(np.argmin(peaks.q_lo))
        over_hi = mid + scale * peaks.q_hi[i_hi] - env.x_max_m
        over_lo = env.x_min_m - (mid + scale * peaks.q_lo[i_lo])
        i = i_hi if over_hi >= over_lo else i_lo
        exc = scale * max(peaks.q_hi[i], -peaks.q_lo[i])
        return (
            f"peak excursion {_fmt(exc)} m ({ACTUATORS[i]}) leaves the stroke: {_fmt(mid)} m +/- that exceeds "
            f"[{_fmt(env.x_min_m)}, {_fmt(env.x_max_m)}] m (stroke {_fmt(env.stroke_m)} m, margin {_fmt(env.margin_m)} m) "
            f"at scale {scale:.3g}; allow scaling (scale_to_fit) or lower the amplitude"
        )
    order, limit, unit, flag = {
        "velocity": (1, env.max_velocity_m_s, "m/s", "scale_to_velocity"),
        "acceleration": (2, env.max_acceleration_m_s2, "m/s^2", "scale_to_acceleration"),
    }[name]
    i = int(np.argmax(peaks.abs_peak[order]))
    value = scale * peaks.abs_peak[order, i]
    return (
        f"peak {name} {_fmt(value)} {unit} ({ACTUATORS[i]}) exceeds the {_fmt(limit)} {unit} limit at scale "
        f"{scale:.3g}; allow scaling ({flag}) or lower the amplitude"
    )


def _usage(ref: ShapedReference, peaks: _Peaks, limited_by: str | None, rate_hz: float) -> ReferenceUsage:
    env, s = ref.envelope, float(ref.scale)
    mid = env.mid_stroke_m
    exc = s * np.maximum(peaks.q_hi, -peaks.q_lo)
    pair = lambda a: (float(a[0]), float(a[1]))  # noqa: E731
    avail = env.excursion_available_m
    return ReferenceUsage(
        duration_s=ref.duration_s,
        fade_s=ref.fade_s,
        scale=s,
        scale_limited_by=limited_by,
        rear_delay_s=ref.rear.delay_s - ref.front.delay_s,
        stroke_m=env.stroke_m,
        margin_m=env.margin_m,
        mid_stroke_m=mid,
        x_min_m=pair(mid + s * peaks.q_lo),
        x_max_m=pair(mid + s * peaks.q_hi),
        excursion_m=pair(exc),
        excursion_available_m=avail,
        excursion_pct=100.0
        * max(
            s * float(peaks.q_hi.max()) / (env.x_max_m - mid),
            -s * float(peaks.q_lo.min()) / (mid - env.x_min_m),
            0.0,
        ),
        peak_velocity_m_s=pair(s * peaks.abs_peak[1]),
        max_velocity_m_s=env.max_velocity_m_s,
        velocity_pct=100.0 * s * float(peaks.abs_peak[1].max()) / env.max_velocity_m_s,
        peak_acceleration_m_s2=pair(s * peaks.abs_peak[2]),
        max_acceleration_m_s2=env.max_acceleration_m_s2,
        acceleration_pct=100.0 * s * float(peaks.abs_peak[2].max()) / env.max_acceleration_m_s2,
        peak_jerk_m_s3=pair(s * peaks.abs_peak[3]),
        check_rate_hz=rate_hz,
        warnings=_warnings(float(exc.max()), avail, s),
    )


# A reference whose peak excursion is below this moves the rig by less than a typical
# position transducer resolves: accepted, with a warning that the scale is probably wrong.
TINY_EXCURSION_M = 1e-4
TINY_EXCURSION_FRACTION = 0.01


def _warnings(excursion_m: float, available_m: float, scale: float) -> tuple[str, ...]:
    if excursion_m < TINY_EXCURSION_M or excursion_m < TINY_EXCURSION_FRACTION * available_m:
        return (
            f"peak excursion {excursion_m * 1e3:.3g} mm is {100 * excursion_m / available_m:.2g} % of the "
            f"{available_m * 1e3:.3g} mm available at scale {scale:.3g}: the rig will barely move; check the scale",
        )
    return ()


def reference_from_table(
    table: Any,
    envelope: RigEnvelope | None = None,
    options: ShapingOptions | None = None,
    bandwidth_hz: float | None = None,
) -> ShapedReference:
    """Shape a reference from a `DisplacementTable` (e.g. `read_displacement_csv(bytes)`): x_front, x_rear."""
    f, r = table.sources(bandwidth_hz or DEFAULT_BANDWIDTH_HZ)
    front, rear = channel_pair(f, r)
    return shape_reference(front, rear, envelope, options)
