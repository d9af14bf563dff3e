"""Fit a displacement to the rig's velocity/acceleration capacity while keeping its damage.

Scaling a whole reference to the rig's velocity limit by lambda keeps lambda^k of its
pseudo-damage (0.19^5 = 0.03 % for a cobblestone road at k = 5). This mode changes only what
the rig cannot do:

1. Split each channel at a frequency f_c into x = x_low + x_high (zero-phase Butterworth,
   complementary: x_high = x - x_low). f_c is the highest candidate at which x_low alone stays
   within `margin` of the limits, so the band that is touched is as narrow as possible.
2. Attenuate the high band only where it is too fast: x' = x_low + g(t) x_high, g(t) in [0, 1]
   the largest gain that keeps |v| <= v_max and |a| <= a_max at each instant; g is made smooth
   (a running minimum over a window of 2 / f_c, then two moving averages inside it, so g never
   exceeds the pointwise requirement) and is 1 wherever the road is within capacity.
3. Check the result (central differences); if g's own slope pushed a peak over, tighten the
   limits and repeat; as a last resort scale the whole channel (reported as `fallback_scale`).

Stroke is not handled here (a road's displacement fits the stroke far more often than its
velocity does); the reference shaping scales for it if allowed. The result reports the damage
kept per channel and slope (pseudo-damage of x' over that of x, displacement ranges), the
largest deviation |x' - x| and refuses, with the numbers, when the damage kept at the floor's
slope falls below a user floor.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage, signal

from roadlab_core.errors import InvalidInput
from roadlab_core.fatigue.damage import DEFAULT_SLOPES, check_slopes, k_key, pseudo_damage
from roadlab_core.fatigue.rainflow import CountSettings, count_cycles

DEFAULT_MARGIN = 0.97  # target fraction of each limit, room for the spline and the fades [1]
FLOOR_SLOPE = 5.0  # the damage floor is checked at this slope [1]
_SPLIT_ORDER = 4  # Butterworth order of the band split (applied forwards and backwards)
_N_SPLITS = 48  # candidate split frequencies, log-spaced
_MIN_SPLIT_HZ = 0.2
_MAX_ITERATIONS = 8


@dataclass(frozen=True)
class ChannelFit:
    """What happened to one channel."""

    name: str
    split_hz: float | None  # None: the channel was within capacity and is unchanged
    min_gain: float  # smallest high-band gain applied [1]
    attenuated_fraction: float  # share of the time with gain < 0.999 [1]
    fallback_scale: float  # whole-channel scale applied last (1 = none) [1]
    damage_kept: dict[str, float]  # k -> D_k(shaped) / D_k(source) [1]
    max_deviation_m: float  # max |x' - x| [m]
    max_deviation_pct: float  # of the source's peak |x| [%]
    peak_velocity_m_s: tuple[float, float]  # (source, shaped)
    peak_acceleration_m_s2: tuple[float, float]  # (source, shaped)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "split_hz": self.split_hz,
            "min_gain": self.min_gain,
            "attenuated_fraction": self.attenuated_fraction,
            "fallback_scale": self.fallback_scale,
            "damage_kept": dict(self.damage_kept),
            "max_deviation_m": self.max_deviation_m,
            "max_deviation_pct": self.max_deviation_pct,
            "peak_velocity_m_s": list(self.peak_velocity_m_s),
            "peak_acceleration_m_s2": list(self.peak_acceleration_m_s2),
        }


@dataclass(frozen=True)
class CapacityFit:
    """Shaped displacement (N, C) [m] and per-channel reports; `global_scale_equivalent` is what scaling
    the whole record to the same limits would have applied (its damage kept is that to the k)."""

    x_m: NDArray[np.float64]
    rate_hz: float
    channels: tuple[ChannelFit, ...]
    max_velocity_m_s: float
    max_acceleration_m_s2: float
    global_scale_equivalent: float
    slopes: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "mode": "keep_damage",
            "rate_hz": self.rate_hz,
            "max_velocity_m_s": self.max_velocity_m_s,
            "max_acceleration_m_s2": self.max_acceleration_m_s2,
            "slopes": list(self.slopes),
            "channels": [c.to_dict() for c in self.channels],
            "global_scale_equivalent": self.global_scale_equivalent,
            "global_scale_damage_kept": {k_key(k): self.global_scale_equivalent**k for k in self.slopes},
            "damage": "pseudo-damage of the displacement, sum n S^k over cycle ranges, shaped / source",
        }


def derivatives(x: NDArray[np.float64], rate_hz: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(v, a) of samples x by second-order central differences (one-sided at the ends)."""
    dt = 1.0 / rate_hz
    v = np.gradient(x, dt, axis=0)
    return v, np.gradient(v, dt, axis=0)


def _split(
    x: NDArray[np.float64], rate_hz: float, fc: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    sos = signal.butter(_SPLIT_ORDER, fc, "low", fs=rate_hz, output="sos")
    low = signal.sosfiltfilt(sos, x)
    return low, x - low


def _gain_limit(c_low: NDArray[np.float64], c_high: NDArray[np.float64], limit: float) -> NDArray[np.float64]:
    """Largest g in [0, 1] with |c_low + g c_high| <= limit at each sample (|c_low| <= limit assumed)."""
    g = np.ones_like(c_low)
    over = np.abs(c_low + c_high) > limit
    ch = c_high[over]
    g[over] = (limit - np.sign(ch) * c_low[over]) / np.abs(ch)
    return np.clip(g, 0.0, 1.0)


def _smooth_gain(g: NDArray[np.float64], half_width: int) -> NDArray[np.float64]:
    """Smooth g from below: running minimum over +-2h, then two moving averages of +-h/2 ... stays <= g."""
    if half_width < 1 or g.min() >= 1.0:
        return g
    m = ndimage.minimum_filter1d(g, size=4 * half_width + 1, mode="nearest")
    box = max(1, half_width) | 1  # odd length, half-width about h/2 each, 2 passes <= h in total
    for _ in range(2):
        m = ndimage.uniform_filter1d(m, size=box, mode="nearest")
    return np.minimum(m, g)


def _peaks(x: NDArray[np.float64], rate_hz: float) -> tuple[float, float]:
    v, a = derivatives(x, rate_hz)
    return float(np.abs(v).max()), float(np.abs(a).max())


def _fit_channel(
    x: NDArray[np.float64], rate_hz: float, vmax: float, amax: float, margin: float
) -> tuple[NDArray[np.float64], float | None, float, float, float]:
    """(shaped x, split Hz, min gain, attenuated fraction, fallback scale) for one channel."""
    pv, pa = _peaks(x, rate_hz)
    if pv <= margin * vmax and pa <= margin * amax:
        return x.copy(), None, 1.0, 0.0, 1.0
    nyq = rate_hz / 2.0
    candidates = np.geomspace(min(0.45 * nyq, 200.0), _MIN_SPLIT_HZ, _N_SPLITS)
    factor = margin
    low = high = None
    fc = float(candidates[-1])
    for f in candidates:
        lo, hi = _split(x, rate_hz, float(f))
        lv, la = _peaks(lo, rate_hz)
        if lv <= 0.9 * factor * vmax and la <= 0.9 * factor * amax:
            low, high, fc = lo, hi, float(f)
            break
    if low is None or high is None:  # even the slowest content is too fast: scale it all
        s = min(margin * vmax / pv, margin * amax / pa)
        return s * x, None, s, 1.0, s
    v_lo, a_lo = derivatives(low, rate_hz)
    v_hi, a_hi = derivatives(high, rate_hz)
    half = max(1, int(round(rate_hz / fc)))  # gain window about 2 periods of f_c
    shaped, g = x, np.ones_like(x)
    for _ in range(_MAX_ITERATIONS):
        g_req = np.minimum(_gain_limit(v_lo, v_hi, factor * vmax), _gain_limit(a_lo, a_hi, factor * amax))
        g = _smooth_gain(g_req, half)
        shaped = low + g * high
        sv, sa = _peaks(shaped, rate_hz)
        if sv <= margin * vmax and sa <= margin * amax:
            break
        factor *= 0.97 * min(margin * vmax / sv, margin * amax / sa, 1.0)
    sv, sa = _peaks(shaped, rate_hz)
    scale = min(1.0, margin * vmax / sv, margin * amax / sa)
    return scale * shaped, fc, float(g.min()), float(np.mean(g < 0.999)), float(scale)


def fit_to_capacity(
    x_m: ArrayLike,
    rate_hz: float,
    max_velocity_m_s: float,
    max_acceleration_m_s2: float,
    *,
    names: Sequence[str] | None = None,
    slopes: Sequence[float] = DEFAULT_SLOPES,
    min_damage_kept: float | None = None,
    margin: float = DEFAULT_MARGIN,
    settings: CountSettings | None = None,
) -> CapacityFit:
    """Attenuate only the content of `x_m` that exceeds the velocity/acceleration capacity.

    Parameters
    ----------
    x_m : (N,) or (N, C) float, displacement samples [m] (e.g. front and rear), uniform at `rate_hz`.
    max_velocity_m_s, max_acceleration_m_s2 : the rig's capacity (RigEnvelope's limits).
    min_damage_kept : floor in (0, 1]; InvalidInput when a channel keeps less at k = 5.
    margin : fraction of each limit aimed at [1].

    Raises
    ------
    InvalidInput for bad input, or when the damage kept is below `min_damage_kept` (the message
    gives the channel, the damage kept and the global-scaling equivalent).
    """
    x = np.asarray(x_m, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] < 16:
        raise InvalidInput(f"displacement must be (N,) or (N, C) with N >= 16, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise InvalidInput("displacement has non-finite samples")
    for name, v in (("rate_hz", rate_hz), ("max_velocity_m_s", max_velocity_m_s),
                    ("max_acceleration_m_s2", max_acceleration_m_s2)):  # fmt: skip
        if not (math.isfinite(v) and v > 0):
            raise InvalidInput(f"{name} must be a positive number, got {v!r}")
    if not (0.5 <= margin <= 1.0):
        raise InvalidInput(f"margin must be in [0.5, 1], got {margin!r}")
    if min_damage_kept is not None and not (0.0 < min_damage_kept <= 1.0):
        raise InvalidInput(f"the damage floor must be a fraction in (0, 1], got {min_damage_kept!r}")
    ks = check_slopes(slopes)
    labels = list(names) if names is not None else [f"channel {i}" for i in range(x.shape[1])]
    if len(labels) != x.shape[1]:
        raise InvalidInput(f"{len(labels)} names for {x.shape[1]} channels")
    out = np.empty_like(x)
    reports = []
    global_scale = 1.0
    for i in range(x.shape[1]):
        xi = x[:, i]
        pv, pa = _peaks(xi, rate_hz)
        global_scale = min(global_scale, max_velocity_m_s / pv if pv else 1.0,
                           max_acceleration_m_s2 / pa if pa else 1.0)  # fmt: skip
        shaped, fc, gmin, frac, scale = _fit_channel(
            xi, rate_hz, max_velocity_m_s, max_acceleration_m_s2, margin
        )
        out[:, i] = shaped
        sv, sa = _peaks(shaped, rate_hz)
        kept = damage_kept(xi, shaped, ks, settings)
        dev = float(np.abs(shaped - xi).max())
        peak = float(np.abs(xi - xi.mean()).max())
        reports.append(
            ChannelFit(
                labels[i],
                fc,
                gmin,
                frac,
                scale,
                kept,
                dev,
                100.0 * dev / peak if peak else 0.0,
                (pv, sv),
                (pa, sa),
            )  # fmt: skip
        )
    result = CapacityFit(out, float(rate_hz), tuple(reports), float(max_velocity_m_s),
                         float(max_acceleration_m_s2), float(global_scale), ks)  # fmt: skip
    if min_damage_kept is not None:
        check_floor(result, min_damage_kept)
    return result


def damage_kept(
    source: ArrayLike,
    shaped: ArrayLike,
    slopes: Sequence[float] = DEFAULT_SLOPES,
    settings: CountSettings | None = None,
) -> dict[str, float]:
    """k -> D_k(shaped) / D_k(source), both counted on the source's class grid (1.0 for a flat source)."""
    src = np.asarray(source, dtype=np.float64)
    new = np.asarray(shaped, dtype=np.float64)
    s = settings or CountSettings()
    if s.class_width is None:  # one class grid for both, so classing cannot favour either
        lo = float(min(src.min(), new.min()))
        span = float(max(src.max(), new.max())) - lo
        count = s.class_count or 1000
        width = span / (count - 1) if span > 0 else 1.0
        s = CountSettings(s.method, s.residue, s.hysteresis, count, width, lo - width / 2.0)
    c_src, c_new = count_cycles(src, s), count_cycles(new, s)
    out = {}
    for k in check_slopes(slopes):
        d_src = pseudo_damage(c_src.ranges, c_src.counts, k)
        out[k_key(k)] = pseudo_damage(c_new.ranges, c_new.counts, k) / d_src if d_src > 0 else 1.0
    return out


def check_floor(result: CapacityFit, floor: float, slope: float = FLOOR_SLOPE) -> None:
    """InvalidInput naming the worst channel when its damage kept at `slope` is below `floor`."""
    key = k_key(slope)
    worst = min(result.channels, key=lambda c: c.damage_kept.get(key, 1.0))
    kept = worst.damage_kept.get(key, 1.0)
    if kept < floor:
        raise InvalidInput(
            f"the rig cannot keep the damage: {worst.name} keeps {100 * kept:.3g} % of its pseudo-damage at "
            f"k = {slope:g}, below the {100 * floor:.3g} % floor (scaling the whole reference would keep "
            f"{100 * result.global_scale_equivalent**slope:.3g} %); lower the floor, use a rig with more "
            f"velocity/acceleration capacity, or shorten the window to the part the rig can follow"
        )
