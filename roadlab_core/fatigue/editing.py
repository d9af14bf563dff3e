"""Fatigue editing: drop the windows of a record that do little damage, keep >= 95 % of every channel's.

A durability block is shortened by cutting out what barely damages anything (smooth road
between the cobbles, standstill), never the big cycles:

1. Damage per window: rfcnt's damage history spreads each cycle's damage over the samples
   between its turning points (``SDMethod.TRANSIENT_23c``), so a window gets the damage of the
   cycles it takes part in, big cycles spanning windows included. Per channel and slope k.
2. A window's importance is its largest share (over channels and slopes) of the total. The
   least important windows are dropped while the dropped share of every channel and slope
   stays within the budget 1 - keep; the first and last window are always kept (the fades).
3. Each cut is moved to a low-level point near the window edge (all channels near their mean
   at once) and the two sides are cross-faded (raised cosine, `fade_s`), so no step or spike
   is spliced in.
4. The edited record is counted again with the full settings; if any channel keeps less than
   `keep` at any slope, the budget is tightened and the edit redone.

Reported: durations and time saved, the windows dropped, the splice times, the damage kept per
channel and slope (re-counted), and how much the range-mean matrix changed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import rfcnt
from numpy.typing import ArrayLike, NDArray

from roadlab_core.errors import InvalidInput
from roadlab_core.fatigue.damage import DEFAULT_SLOPES, check_slopes, k_key, pseudo_damage
from roadlab_core.fatigue.rainflow import CountSettings, count_cycles, range_mean_matrix

DEFAULT_KEEP = 0.95  # damage kept of every channel and slope [1]
DEFAULT_WINDOW_S = 1.0  # editing window [s]
DEFAULT_FADE_S = 0.1  # cross-fade at each splice [s]
_HISTORY_CLASSES = 256  # classes of the damage-history count (attribution only)
_MATRIX_BINS = 16


@dataclass(frozen=True)
class EditResult:
    """The edited record (M, C) and what the edit did."""

    x: NDArray[np.float64]
    rate_hz: float
    names: tuple[str, ...]
    source_duration_s: float
    edited_duration_s: float
    dropped_windows_s: tuple[tuple[float, float], ...]  # source times of the dropped stretches
    splices_s: tuple[float, ...]  # source times where the cuts were made
    damage_kept: dict[str, dict[str, float]]  # channel -> k -> kept fraction (re-counted)
    matrix_change: dict[str, float]  # channel -> sum |M_edit - M_src| / sum M_src (range-mean, 16x16)
    keep: float
    window_s: float
    fade_s: float

    @property
    def time_saved_s(self) -> float:
        return self.source_duration_s - self.edited_duration_s

    def to_dict(self) -> dict[str, Any]:
        return {
            "source_duration_s": self.source_duration_s,
            "edited_duration_s": self.edited_duration_s,
            "time_saved_s": self.time_saved_s,
            "time_saved_pct": 100.0 * self.time_saved_s / self.source_duration_s
            if self.source_duration_s
            else 0.0,
            "dropped_windows_s": [list(w) for w in self.dropped_windows_s],
            "splices_s": list(self.splices_s),
            "damage_kept": self.damage_kept,
            "range_mean_matrix_change": self.matrix_change,
            "settings": {"keep": self.keep, "window_s": self.window_s, "fade_s": self.fade_s},
        }


def damage_history(
    x: NDArray[np.float64], k: float, settings: CountSettings | None = None
) -> NDArray[np.float64]:
    """(N,) damage attributed to each sample (amplitude^k, C = 1; only its distribution matters)."""
    s = settings or CountSettings()
    lo, span = float(x.min()), float(np.ptp(x))
    if span == 0.0:
        return np.zeros(x.size)
    width = span / (_HISTORY_CLASSES - 1)
    res = rfcnt.rfc(
        np.ascontiguousarray(x, dtype=np.float64),
        class_width=width,
        class_count=_HISTORY_CLASSES,
        class_offset=lo - width / 2.0,
        hysteresis=width if s.hysteresis is None else s.hysteresis,
        residual_method=rfcnt.ResidualMethod.NONE,
        spread_damage=rfcnt.SDMethod.TRANSIENT_23c,
        use_ASTM=s.method == "astm",
        wl={"sx": 1.0, "nx": 1.0, "k": float(k)},
    )
    return np.asarray(res["dh"], dtype=np.float64)


def _low_level_index(x: NDArray[np.float64], lo: int, hi: int) -> int:
    """Sample in [lo, hi) where all channels are closest to their means together."""
    seg = x[lo:hi]
    z = np.abs(seg - x.mean(axis=0)) / (x.std(axis=0) + 1e-300)
    return lo + int(np.argmin(z.sum(axis=1)))


def _splice(x: NDArray[np.float64], keep_runs: list[tuple[int, int]], fade: int) -> NDArray[np.float64]:
    """Concatenate the kept runs [a, b) with raised-cosine cross-fades of `fade` samples."""
    out = x[keep_runs[0][0] : keep_runs[0][1]].copy()
    for a, b in keep_runs[1:]:
        nxt = x[a:b]
        f = min(fade, out.shape[0] // 2, nxt.shape[0] // 2)
        if f < 1:
            out = np.vstack([out, nxt])
            continue
        w = (0.5 - 0.5 * np.cos(np.pi * (np.arange(f) + 0.5) / f))[:, None]
        blend = out[-f:] * (1.0 - w) + nxt[:f] * w
        out = np.vstack([out[:-f], blend, nxt[f:]])
    return out


def edit_for_damage(
    x: ArrayLike,
    rate_hz: float,
    *,
    names: Sequence[str] | None = None,
    keep: float = DEFAULT_KEEP,
    window_s: float = DEFAULT_WINDOW_S,
    fade_s: float = DEFAULT_FADE_S,
    slopes: Sequence[float] = DEFAULT_SLOPES,
    settings: CountSettings | None = None,
) -> EditResult:
    """Shorten `x` ((N,) or (N, C), uniform at `rate_hz`) keeping >= `keep` of every channel's pseudo-damage."""
    data = np.asarray(x, dtype=np.float64)
    if data.ndim == 1:
        data = data[:, None]
    if data.ndim != 2 or not np.all(np.isfinite(data)):
        raise InvalidInput(f"the record must be (N,) or (N, C) finite samples, got shape {data.shape}")
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise InvalidInput(f"rate_hz must be positive, got {rate_hz!r}")
    if not (0.5 <= keep <= 1.0):
        raise InvalidInput(f"keep must be a fraction in [0.5, 1], got {keep!r}")
    win = int(round(window_s * rate_hz))
    fade = int(round(fade_s * rate_hz))
    if win < 4 or fade < 1 or fade > win // 2:
        raise InvalidInput(
            f"window {window_s!r} s and fade {fade_s!r} s: need window >= 4 samples, 0 < fade <= window / 2"
        )
    n, n_ch = data.shape
    n_win = n // win
    if n_win < 3:
        raise InvalidInput(f"the record ({n / rate_hz:.3g} s) is shorter than three {window_s:g} s windows")
    labels = tuple(names) if names is not None else tuple(f"channel {i}" for i in range(n_ch))
    if len(labels) != n_ch:
        raise InvalidInput(f"{len(labels)} names for {n_ch} channels")
    ks = check_slopes(slopes)
    edges = np.r_[np.arange(n_win) * win, n]
    shares = np.zeros((n_win, n_ch, len(ks)))
    for c in range(n_ch):
        for j, k in enumerate(ks):
            dh = damage_history(data[:, c], k, settings)
            per = np.add.reduceat(dh, edges[:-1])
            total = per.sum()
            shares[:, c, j] = per / total if total > 0 else 0.0
    importance = shares.reshape(n_win, -1).max(axis=1)
    order = [int(i) for i in np.argsort(importance, kind="stable") if 0 < i < n_win - 1]
    full = {lab: _counts(data[:, c], settings) for c, lab in enumerate(labels)}
    budget = 1.0 - keep
    best: EditResult | None = None
    for _ in range(8):
        dropped = _choose(order, shares, budget)
        result = _edit(
            data, rate_hz, labels, edges, dropped, win, fade, ks, settings, full, keep, window_s, fade_s
        )
        worst = min(v for d in result.damage_kept.values() for v in d.values())
        if worst >= keep:
            best = result
            break
        budget *= 0.6
    if best is None:  # keep everything: an unedited record always qualifies
        best = _edit(
            data, rate_hz, labels, edges, set(), win, fade, ks, settings, full, keep, window_s, fade_s
        )
    return best


def _choose(order: list[int], shares: NDArray[np.float64], budget: float) -> set[int]:
    used = np.zeros(shares.shape[1:])
    dropped = set()
    for i in order:
        if np.all(used + shares[i] <= budget):
            used += shares[i]
            dropped.add(i)
    return dropped


def _counts(x: NDArray[np.float64], settings: CountSettings | None) -> Any:
    return count_cycles(x, settings)


def _edit(
    data: NDArray[np.float64],
    rate_hz: float,
    labels: tuple[str, ...],
    edges: NDArray[np.int64],
    dropped: set[int],
    win: int,
    fade: int,
    ks: tuple[float, ...],
    settings: CountSettings | None,
    full: dict[str, Any],
    keep: float,
    window_s: float,
    fade_s: float,
) -> EditResult:
    n_win = edges.size - 1
    runs: list[tuple[int, int]] = []  # kept runs of windows [first, last]
    for i in range(n_win):
        if i in dropped:
            continue
        if runs and runs[-1][1] == i - 1:
            runs[-1] = (runs[-1][0], i)
        else:
            runs.append((i, i))
    quarter = max(1, win // 4)
    keep_runs: list[tuple[int, int]] = []
    splices: list[float] = []
    dropped_s: list[tuple[float, float]] = []
    for r, (first, last) in enumerate(runs):
        a, b = int(edges[first]), int(edges[last + 1])
        if r > 0:  # start at a low-level point near the window edge (and half a fade early)
            a = _low_level_index(data, a, min(a + quarter, b - 1)) - fade // 2
        if r < len(runs) - 1:
            b = _low_level_index(data, max(b - quarter, a + 1), b) + fade - fade // 2
        keep_runs.append((max(a, 0), min(b, data.shape[0])))
    for (_, b0), (a1, _) in zip(keep_runs[:-1], keep_runs[1:], strict=True):
        dropped_s.append((b0 / rate_hz, a1 / rate_hz))
        splices.append(b0 / rate_hz)
    edited = _splice(data, keep_runs, fade) if len(keep_runs) > 1 else data.copy()
    kept: dict[str, dict[str, float]] = {}
    change: dict[str, float] = {}
    for c, lab in enumerate(labels):
        src = full[lab]
        s = CountSettings(
            src.settings.method, src.settings.residue, src.hysteresis, src.classes.count,
            src.classes.width, src.classes.offset,
        )  # fmt: skip
        new = count_cycles(np.clip(edited[:, c], data[:, c].min(), data[:, c].max()), s)
        kept[lab] = {}
        for k in ks:
            d_src = pseudo_damage(src.ranges, src.counts, k)
            kept[lab][k_key(k)] = pseudo_damage(new.ranges, new.counts, k) / d_src if d_src > 0 else 1.0
        m_src = range_mean_matrix(src, _MATRIX_BINS, _MATRIX_BINS).counts
        m_new = range_mean_matrix(new, _MATRIX_BINS, _MATRIX_BINS).counts
        change[lab] = float(np.abs(m_new - m_src).sum() / max(m_src.sum(), 1e-300))
    return EditResult(
        x=edited,
        rate_hz=float(rate_hz),
        names=labels,
        source_duration_s=data.shape[0] / rate_hz,
        edited_duration_s=edited.shape[0] / rate_hz,
        dropped_windows_s=tuple(dropped_s),
        splices_s=tuple(splices),
        damage_kept=kept,
        matrix_change=change,
        keep=keep,
        window_s=window_s,
        fade_s=fade_s,
    )
