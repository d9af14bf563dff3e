"""The harmonic (Fourier) series of the paper's Eq. 1 (corrected) and its analytic calculus.

a(t) = sum_i A_i cos(2 pi f_i t) + B_i sin(2 pi f_i t)          (acceleration, m/s^2)
x(t) = -sum_i (A_i cos + B_i sin) / (2 pi f_i)^2                 (displacement, m)

Every derivative is analytic, which is why the controller (needing x_r and three
derivatives) is fed from this form rather than from sampled data.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class HarmonicSeries:
    """A sum of sinusoids of the *acceleration*.

    frequencies_hz : (K,) float, Hz, all > 0
    cos, sin : (K,) float, coefficients A_i, B_i in the acceleration unit (SI: m/s^2)
    t0_s : time origin of the series, seconds (t is evaluated as t - t0_s)
    """

    frequencies_hz: NDArray[np.float64]
    cos: NDArray[np.float64]
    sin: NDArray[np.float64]
    t0_s: float = 0.0

    def __post_init__(self) -> None:
        f = np.asarray(self.frequencies_hz, dtype=float)
        a = np.asarray(self.cos, dtype=float)
        b = np.asarray(self.sin, dtype=float)
        if not (f.shape == a.shape == b.shape and f.ndim == 1):
            raise ValueError("frequencies_hz, cos and sin must be 1-D arrays of equal length")
        if f.size and not np.all(f > 0):
            raise ValueError("frequencies must be positive (remove the mean before fitting)")
        object.__setattr__(self, "frequencies_hz", f)
        object.__setattr__(self, "cos", a)
        object.__setattr__(self, "sin", b)

    @property
    def k(self) -> int:
        return int(self.frequencies_hz.size)

    @property
    def amplitudes(self) -> NDArray[np.float64]:
        """Acceleration amplitude sqrt(A^2 + B^2) per frequency (m/s^2)."""
        return np.hypot(self.cos, self.sin)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form; ``from_dict(to_dict())`` rebuilds an identical series (floats round-trip exactly)."""
        return {
            "kind": "harmonic",
            "frequencies_hz": self.frequencies_hz.tolist(),
            "cos": self.cos.tolist(),
            "sin": self.sin.tolist(),
            "t0_s": float(self.t0_s),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> HarmonicSeries:
        try:
            return cls(
                np.asarray(data["frequencies_hz"], dtype=float),
                np.asarray(data["cos"], dtype=float),
                np.asarray(data["sin"], dtype=float),
                float(data.get("t0_s", 0.0)),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"not a valid harmonic series: {exc}") from exc

    def acceleration(self, t: ArrayLike, order: int = 0) -> NDArray[np.float64]:
        """d^order a / dt^order at times t (s); order 0 is the fitted acceleration itself."""
        return self._evaluate(t, order, gain_power=0)

    def displacement(self, t: ArrayLike, order: int = 0) -> NDArray[np.float64]:
        """d^order x / dt^order (m, m/s, m/s^2, m/s^3 for order 0..3) of the double integral of a.

        The double integral has no constant or linear term: each harmonic integrates to a
        harmonic, so the displacement is zero-mean and bounded.
        """
        return self._evaluate(t, order, gain_power=-2)

    def _evaluate(self, t: ArrayLike, order: int, gain_power: int) -> NDArray[np.float64]:
        if order < 0:
            raise ValueError("order must be >= 0")
        tt = np.asarray(t, dtype=float) - self.t0_s
        if self.k == 0:
            return np.zeros_like(tt)
        w = 2.0 * np.pi * self.frequencies_hz
        # d^n/dt^n of cos(w t) = w^n cos(w t + n pi/2), and integrating twice is n = -2.
        n = order + gain_power
        gain = w**n
        phase = np.outer(tt.ravel(), w) + n * np.pi / 2.0
        out = np.cos(phase) @ (self.cos * gain) + np.sin(phase) @ (self.sin * gain)
        return out.reshape(tt.shape)
