"""Fatigue damage spectrum (FDS): pseudo-damage of a bank of single-degree-of-freedom oscillators.

Each oscillator (natural frequency f_n, quality factor Q, damping ratio 1 / (2 Q)) is shaken
by the channel as base motion; its relative displacement z(t) [m] is rainflow-counted and
D(f_n) = sum n_i * (range of z)_i^k (C = 1, the same pseudo-damage as a channel's). Two
surfaces, or a road and a rig, that do the same damage to every oscillator do the same damage
to any lightly damped part with the same slope k; that is what the FDS compares.

Input: ``"acceleration"`` (m/s^2, Z/A = -1 / (s^2 + 2 zeta w_n s + w_n^2)) or
``"displacement"`` (m, Z/Y = -s^2 / (s^2 + 2 zeta w_n s + w_n^2)). The oscillators are
discretised with a first-order hold (scipy ``cont2discrete(method="foh")``), accurate for
f_n up to a tenth of the sample rate, the highest f_n accepted is a quarter of it.

Closed form for a steady sine a0 sin(2 pi f t) over T seconds (acceleration input):
D = f T (2 a0 |H(f)|)^k, |H| = 1 / (w_n^2 sqrt((1 - r^2)^2 + (r / Q)^2)), r = f / f_n.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal

from roadlab_core.errors import InvalidInput
from roadlab_core.fatigue.damage import DEFAULT_SLOPES, check_slopes, k_key, pseudo_damage
from roadlab_core.fatigue.rainflow import CountSettings, count_cycles, validate_series

DEFAULT_Q = 10.0  # quality factor of the oscillators (damping ratio 5 %) [1]
InputKind = Literal["acceleration", "displacement"]


@dataclass(frozen=True)
class FatigueDamageSpectrum:
    """D(f_n) per slope: ``damage[k_key(k)]`` is (F,) over ``frequencies_hz``; unit m^k (relative displacement)."""

    frequencies_hz: NDArray[np.float64]
    q: float
    input_kind: str
    slopes: tuple[float, ...]
    damage: dict[str, NDArray[np.float64]]

    def to_dict(self) -> dict[str, Any]:
        return {
            "frequencies_hz": self.frequencies_hz.tolist(),
            "q": self.q,
            "input": self.input_kind,
            "response": "relative displacement [m]",
            "slopes": list(self.slopes),
            "damage": {k: v.tolist() for k, v in self.damage.items()},
        }


def sdof_response(
    series: ArrayLike,
    sample_rate_hz: float,
    fn_hz: float,
    q: float = DEFAULT_Q,
    input_kind: InputKind = "acceleration",
) -> NDArray[np.float64]:
    """Relative displacement z(t) [m] of one oscillator under the base motion `series` (zero initial state)."""
    x = validate_series(series)
    if not (sample_rate_hz > 0 and math.isfinite(sample_rate_hz)):
        raise InvalidInput(f"sample rate must be positive, got {sample_rate_hz!r}")
    if not (0 < fn_hz <= sample_rate_hz / 4.0):
        raise InvalidInput(
            f"natural frequency {fn_hz:g} Hz must be in (0, {sample_rate_hz / 4:g}] Hz (rate / 4)"
        )
    if not (q > 0.5 and math.isfinite(q)):
        raise InvalidInput(f"Q must be > 0.5 (under-damped), got {q!r}")
    w = 2.0 * math.pi * fn_hz
    den = [1.0, w / q, w * w]
    num = [-1.0] if input_kind == "acceleration" else [-1.0, 0.0, 0.0]
    if input_kind not in ("acceleration", "displacement"):
        raise InvalidInput(f"input must be acceleration or displacement, got {input_kind!r}")
    b, a, _ = signal.cont2discrete((num, den), 1.0 / sample_rate_hz, method="foh")
    return np.asarray(signal.lfilter(np.ravel(b), np.ravel(a), x), dtype=np.float64)


def fatigue_damage_spectrum(
    series: ArrayLike,
    sample_rate_hz: float,
    frequencies_hz: Sequence[float] | None = None,
    q: float = DEFAULT_Q,
    slopes: Sequence[float] = DEFAULT_SLOPES,
    input_kind: InputKind = "acceleration",
    settings: CountSettings | None = None,
) -> FatigueDamageSpectrum:
    """FDS of one channel. Default frequencies: 30 log-spaced from 1 Hz to min(100 Hz, rate / 4)."""
    ks = check_slopes(slopes)
    if frequencies_hz is None:
        fmax = min(100.0, sample_rate_hz / 4.0)
        f = np.geomspace(1.0, fmax, 30) if fmax > 1.0 else np.array([fmax])
    else:
        f = np.asarray(frequencies_hz, dtype=np.float64)
    if f.ndim != 1 or f.size == 0:
        raise InvalidInput("give at least one natural frequency")
    damage = {k_key(k): np.zeros(f.size) for k in ks}
    for i, fn in enumerate(f):
        z = sdof_response(series, sample_rate_hz, float(fn), q, input_kind)
        c = count_cycles(z, settings)
        for k in ks:
            damage[k_key(k)][i] = pseudo_damage(c.ranges, c.counts, k)
    return FatigueDamageSpectrum(f, float(q), input_kind, ks, damage)


def sine_fds_closed_form(
    amplitude: float, frequency_hz: float, duration_s: float, fn_hz: ArrayLike, q: float, k: float
) -> NDArray[np.float64]:
    """Closed-form D(f_n) of a steady acceleration sine (see the module docstring)."""
    fn = np.asarray(fn_hz, dtype=np.float64)
    w = 2.0 * np.pi * fn
    r = frequency_hz / fn
    h = 1.0 / (w * w * np.sqrt((1.0 - r * r) ** 2 + (r / q) ** 2))
    return frequency_hz * duration_s * (2.0 * amplitude * h) ** k
