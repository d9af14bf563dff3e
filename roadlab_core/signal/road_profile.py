"""ISO 8608 random road profiles: elevation along distance for a road class A-H.

The displacement PSD of ISO 8608 is G_d(n) = G_d(n0) (n / n0)^-w with n0 = 0.1 cycles/m and
w = 2 (n: spatial frequency, cycles/m). G_d(n0) per class is the geometric mean of the class
band (A 16e-6 ... H 262144e-6 m^3, a factor 4 per class). The profile is the sum of harmonics
at n_k = k / L with amplitude sqrt(2 G_d(n_k) dn) and uniformly random phase (deterministic
amplitudes: the discrete spectrum matches the PSD exactly), evaluated by one inverse FFT.

Only spatial frequencies inside [n_min, n_max] (ISO 8608's band 0.011-2.83 cycles/m by
default, clipped to the sampling Nyquist 1 / (2 dx)) are present, so the variance is the
closed form sigma^2 = G_d(n0) n0^2 (1/n_min - 1/n_max) up to the discretisation of the band.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

N0_CYCLES_PER_M = 0.1  # reference spatial frequency of ISO 8608 [cycles/m]
WAVINESS = 2.0  # ISO 8608 exponent w
# geometric-mean displacement PSD at n0 per class [m^3]
CLASS_GD_N0_M3: dict[str, float] = {c: 16e-6 * 4.0**i for i, c in enumerate("ABCDEFGH")}
N_MIN_CYCLES_PER_M = 0.011  # ISO 8608 band, lower end [cycles/m]
N_MAX_CYCLES_PER_M = 2.83  # ISO 8608 band, upper end [cycles/m]


def iso8608_psd(road_class: str, n_cycles_per_m: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """One-sided displacement PSD G_d(n) [m^3] (= m^2 per cycle/m) of an ISO 8608 class."""
    gd0 = _class_level(road_class)
    n = np.asarray(n_cycles_per_m, dtype=float)
    return gd0 * (n / N0_CYCLES_PER_M) ** (-WAVINESS)


def iso8608_profile(
    road_class: str,
    length_m: float,
    dx_m: float,
    seed: int,
    *,
    n_min_cycles_per_m: float = N_MIN_CYCLES_PER_M,
    n_max_cycles_per_m: float = N_MAX_CYCLES_PER_M,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A random road profile of class `road_class` ("A".."H").

    Parameters
    ----------
    length_m : road length L [m], > 0 (the profile is periodic with period L)
    dx_m : sample spacing [m], > 0 and < length_m / 2
    seed : seed of the random phases (same seed -> same road)
    n_min_cycles_per_m, n_max_cycles_per_m : spatial frequency band kept [cycles/m];
        n_max is clipped to the Nyquist frequency 1 / (2 dx)

    Returns
    -------
    distance_m : (M,) float, 0, dx, 2 dx, ... < length_m
    elevation_m : (M,) float, zero-mean elevation [m]
    """
    gd0 = _class_level(road_class)
    if not (np.isfinite(length_m) and length_m > 0):
        raise ValueError(f"length_m must be positive, got {length_m}")
    if not (np.isfinite(dx_m) and 0 < dx_m < length_m / 2):
        raise ValueError(f"dx_m must be positive and below length_m / 2, got {dx_m}")
    if not (0 < n_min_cycles_per_m < n_max_cycles_per_m):
        raise ValueError("need 0 < n_min_cycles_per_m < n_max_cycles_per_m")
    m = int(np.floor(length_m / dx_m + 1e-9))
    period_m = m * dx_m
    dn = 1.0 / period_m
    k = np.arange(m // 2 + 1)
    n = k * dn
    n_max = min(n_max_cycles_per_m, 0.5 / dx_m)
    band = (n >= n_min_cycles_per_m) & (n <= n_max) & (k > 0)
    if m % 2 == 0:
        band &= k < m // 2  # the Nyquist bin cannot carry a random phase
    if not np.any(band):
        raise ValueError("no spatial frequency of the ISO 8608 band fits this length and spacing")
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0.0, 2.0 * np.pi, size=n.size)
    amp = np.zeros(n.size)
    amp[band] = np.sqrt(2.0 * gd0 * (n[band] / N0_CYCLES_PER_M) ** (-WAVINESS) * dn)
    # x_j = sum_k amp_k cos(2 pi k j / m + phase_k)  ==  irfft of (m/2) amp e^{i phase}
    spectrum = 0.5 * m * amp * np.exp(1j * phase)
    elevation = np.asarray(np.fft.irfft(spectrum, n=m), dtype=np.float64)
    distance = np.arange(m, dtype=np.float64) * dx_m
    return distance, elevation


def iso8608_variance_m2(
    road_class: str,
    n_min_cycles_per_m: float = N_MIN_CYCLES_PER_M,
    n_max_cycles_per_m: float = N_MAX_CYCLES_PER_M,
) -> float:
    """Closed-form elevation variance [m^2] of the class band-limited to [n_min, n_max]."""
    gd0 = _class_level(road_class)
    return gd0 * N0_CYCLES_PER_M**2 * (1.0 / n_min_cycles_per_m - 1.0 / n_max_cycles_per_m)


def _class_level(road_class: str) -> float:
    key = str(road_class).strip().upper()
    if key not in CLASS_GD_N0_M3:
        raise ValueError(f"unknown ISO 8608 road class {road_class!r}; expected one of A-H")
    return CLASS_GD_N0_M3[key]
