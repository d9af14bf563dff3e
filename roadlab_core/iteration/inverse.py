"""A regularised inverse of a MIMO FRF, per frequency line, zeroed outside the band and where coherence is low.

Per line H = U S V^H (p responses x m drives). Tikhonov: Z = V diag(s / (s^2 + lam^2)) U^H with
lam = regularisation x s_max (relative, so one setting fits every line); truncated SVD: the
singular values below regularisation x s_max are dropped. Lines outside the band, and lines
where any response's multiple coherence is below `min_coherence`, get Z = 0: the iteration
does not correct what the model does not know. The band's edges are tapered (raised cosine
over `taper` of each edge frequency) so that the correction has no sharp spectral edge.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sp_fft

from roadlab_core.errors import InvalidInput
from roadlab_core.iteration.frf import FrfEstimate

Method = Literal["tikhonov", "tsvd"]
METHODS: tuple[str, ...] = ("tikhonov", "tsvd")
DEFAULT_REGULARISATION = 0.05  # relative to the largest singular value of the line [1]
DEFAULT_MIN_COHERENCE = 0.6  # lines below it are not corrected [1]
DEFAULT_TAPER = 0.2  # band-edge taper, fraction of the edge frequency [1]

Gain = float | Callable[[NDArray[np.float64]], NDArray[np.float64]]


@dataclass(frozen=True)
class InverseModel:
    """Z(f), drive per response unit, on the FRF's lines.

    frequency_hz : (F,) Hz; z : (F, m, p) complex; weight : (F,) band taper in [0, 1]
    (0 = line not corrected); band_hz, method, regularisation, min_coherence as built.
    """

    frequency_hz: NDArray[np.float64]
    z: NDArray[np.complex128]
    weight: NDArray[np.float64]
    band_hz: tuple[float, float]
    method: str
    regularisation: float
    min_coherence: float

    @property
    def active_lines(self) -> int:
        return int(np.count_nonzero(self.weight > 0))

    def apply(
        self, signal_: ArrayLike, rate_hz: float, gain: Gain = 1.0, *, periodic: bool = False
    ) -> NDArray[np.float64]:
        """Drive (N, m) that this inverse gives for a response-space signal (N, p), times gain(f).

        The signal is zero-padded (to at least twice its length) so the non-causal inverse does
        not wrap around, unless `periodic` (the record is one period of a repeated block: the
        product is circular on N samples). Z is interpolated linearly (real and imaginary parts)
        onto the FFT bins.
        """
        e = np.asarray(signal_, dtype=float)
        if e.ndim == 1:
            e = e[:, None]
        p = self.z.shape[2]
        if e.ndim != 2 or e.shape[1] != p:
            raise InvalidInput(f"signal must have shape (N, {p}) for this inverse, got {e.shape}")
        n = e.shape[0]
        n_fft = n if periodic else sp_fft.next_fast_len(2 * n, real=True)
        spec = sp_fft.rfft(e, n=n_fft, axis=0)  # (K, p)
        f_bins = sp_fft.rfftfreq(n_fft, 1.0 / rate_hz)
        zb = _interpolate(self.frequency_hz, self.z * self.weight[:, None, None], f_bins)  # (K, m, p)
        g = np.broadcast_to(
            gain(f_bins) if callable(gain) else np.full(f_bins.size, float(gain)), f_bins.shape
        )
        out = sp_fft.irfft(np.einsum("kmp,kp->km", zb, spec) * g[:, None], n=n_fft, axis=0)
        return np.asarray(out[:n], dtype=float)


def _interpolate(
    f: NDArray[np.float64], z: NDArray[np.complex128], f_new: NDArray[np.float64]
) -> NDArray[np.complex128]:
    flat = z.reshape(f.size, -1)
    out = np.empty((f_new.size, flat.shape[1]), dtype=complex)
    for j in range(flat.shape[1]):
        out[:, j] = np.interp(f_new, f, flat[:, j].real, left=0.0, right=0.0) + 1j * np.interp(
            f_new, f, flat[:, j].imag, left=0.0, right=0.0
        )
    return out.reshape((f_new.size, *z.shape[1:]))


def band_weight(
    frequency_hz: ArrayLike, band_hz: tuple[float, float], taper: float = DEFAULT_TAPER
) -> NDArray[np.float64]:
    """1 inside [f_lo (1 + taper), f_hi (1 - taper)], raised-cosine to 0 at f_lo and f_hi, 0 outside."""
    f = np.asarray(frequency_hz, dtype=float)
    lo, hi = band_hz
    w = ((f >= lo) & (f <= hi)).astype(float)
    if taper > 0:
        a, b = lo, lo * (1.0 + taper)
        rise = (f > a) & (f < b)
        w[rise] = 0.5 - 0.5 * np.cos(math.pi * (f[rise] - a) / (b - a))
        c, d = hi * (1.0 - taper), hi
        fall = (f > c) & (f < d)
        w[fall] = 0.5 + 0.5 * np.cos(math.pi * (f[fall] - c) / (d - c))
    return w


def regularised_inverse(
    frf: FrfEstimate,
    band_hz: tuple[float, float],
    *,
    method: str = "tikhonov",
    regularisation: float = DEFAULT_REGULARISATION,
    min_coherence: float = DEFAULT_MIN_COHERENCE,
    taper: float = DEFAULT_TAPER,
) -> InverseModel:
    """Regularised (pseudo-)inverse Z (F, m, p) of the FRF H (F, p, m); see the module docstring."""
    if method not in METHODS:
        raise InvalidInput(f"inverse method must be one of {', '.join(METHODS)}, got {method!r}")
    lo, hi = (float(b) for b in band_hz)
    nyquist = frf.rate_hz / 2
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi <= nyquist):
        raise InvalidInput(f"band must satisfy 0 < low < high <= {nyquist:g} Hz, got {band_hz!r}")
    if not (math.isfinite(regularisation) and 0.0 <= regularisation < 1.0):
        raise InvalidInput(f"regularisation must be in [0, 1), got {regularisation!r}")
    if not (0.0 <= min_coherence < 1.0):
        raise InvalidInput(f"min_coherence must be in [0, 1), got {min_coherence!r}")
    if not (0.0 <= taper < 0.5):
        raise InvalidInput(f"taper must be in [0, 0.5), got {taper!r}")
    u, s, vh = np.linalg.svd(frf.h, full_matrices=False)  # (F,p,k) (F,k) (F,k,m)
    s_max = s[:, :1]
    if method == "tikhonov":
        lam = regularisation * s_max
        with np.errstate(divide="ignore", invalid="ignore"):
            s_inv = np.where(s > 0, s / (s**2 + lam**2), 0.0)
    else:
        keep = s >= regularisation * s_max
        with np.errstate(divide="ignore"):
            s_inv = np.where(keep & (s > 0), 1.0 / np.where(s > 0, s, 1.0), 0.0)
    z = np.einsum("fkm,fk,fpk->fmp", np.conj(vh), s_inv, np.conj(u))
    weight = band_weight(frf.frequency_hz, (lo, hi), taper)
    weight[np.min(frf.coherence, axis=1) < min_coherence] = 0.0
    weight[s_max[:, 0] <= 0] = 0.0
    return InverseModel(
        frequency_hz=frf.frequency_hz,
        z=z,
        weight=weight,
        band_hz=(lo, hi),
        method=method,
        regularisation=float(regularisation),
        min_coherence=float(min_coherence),
    )


def inverse_from_h(
    frequency_hz: ArrayLike, h: ArrayLike, band_hz: tuple[float, float], *, taper: float = 0.0
) -> InverseModel:
    """Exact inverse (pinv per line) of a known model H (F, p, m): for tests and model studies."""
    f = np.asarray(frequency_hz, dtype=float)
    hh = np.asarray(h, dtype=complex)
    z = np.linalg.pinv(hh)
    return InverseModel(
        f, z, band_weight(f, band_hz, taper), (float(band_hz[0]), float(band_hz[1])), "exact", 0.0, 0.0
    )
