"""Small analytic references for the closed-loop tests (multi-sine with a C^3 fade-in), independent of the reference shaping."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np


def multisine(
    duration_s: float = 3.0,
    amplitude_m: float = 0.005,
    freqs_hz: tuple[float, ...] = (1.3, 4.1, 9.7),
    rear_delay_s: float = 0.1,
    mid_m: float = 0.0625,
    fade_s: float = 0.5,
    rate_hz: float = 1000.0,
) -> SimpleNamespace:
    """x = mid + g(t) sum A_k sin(w_k (t - d)), with exact v, a, jerk (product rule on the fade g)."""
    t = np.arange(int(round(duration_s * rate_hz))) / rate_hz
    out = {k: np.zeros((t.size, 2)) for k in ("x", "v", "a", "j")}
    s = np.clip(t / fade_s, 0.0, 1.0)
    inside = (t < fade_s).astype(float)
    g = s**4 * (35 - 84 * s + 70 * s**2 - 20 * s**3)
    g1 = inside * 140 * s**3 * (1 - s) ** 3 / fade_s
    g2 = inside * 420 * s**2 * (1 - s) ** 2 * (1 - 2 * s) / fade_s**2
    g3 = inside * 840 * s * (1 - s) * (5 * s**2 - 5 * s + 1) / fade_s**3
    for i, d in enumerate((0.0, rear_delay_s)):
        y = np.zeros((4, t.size))
        for k, f in enumerate(freqs_hz):
            w = 2 * np.pi * f
            a = amplitude_m / (k + 1)
            ph = w * (t - d)
            y += np.array(
                [a * np.sin(ph), a * w * np.cos(ph), -a * w**2 * np.sin(ph), -a * w**3 * np.cos(ph)]
            )
        out["x"][:, i] = mid_m + g * y[0]
        out["v"][:, i] = g * y[1] + g1 * y[0]
        out["a"][:, i] = g * y[2] + 2 * g1 * y[1] + g2 * y[0]
        out["j"][:, i] = g * y[3] + 3 * g1 * y[2] + 3 * g2 * y[1] + g3 * y[0]
    return SimpleNamespace(t_s=t, x_m=out["x"], v_m_s=out["v"], a_m_s2=out["a"], j_m_s3=out["j"])
