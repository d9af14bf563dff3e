"""MIMO frequency response (H1 estimate) of response channels to drive channels, with coherence.

Welch averaging (scipy.signal.csd / welch): Hann window, overlap, one-sided spectral densities.
With m drives x and p responses y, per frequency line

    G_xx = E[X X^H] (m, m),  G_yx = E[Y X^H] (p, m),  H1 = G_yx G_xx^-1 (p, m)

so that Y = H1 X. The multiple coherence of response a with all drives is
gamma^2_a = (G_yx G_xx^-1 G_xy)_aa / G_yy,aa. The normalised random error of |H_ab|
(Bendat & Piersol, Random Data, ch. 9: the unexplained response spectrum over the conditioned
drive's contribution; a small-error approximation)

    eps[|H_ab|] = sqrt((1 - gamma^2_a) G_yy,a / (2 (n_d - m + 1) |H_ab|^2 G_bb.rest))

with G_bb.rest = 1 / (G_xx^-1)_bb drive b's spectrum with the other drives removed (for one
drive the familiar sqrt(1 - gamma^2) / (|gamma| sqrt(2 n_d))); the phase error is the same in rad. n_d is the number
of averaged segments (with overlap the segments are not independent: the formula is then
slightly optimistic, e.g. about 5 % for 50 % Hann overlap).

Estimates of several records (identification, then each iteration's drive/response pair) are
merged by averaging their spectral matrices weighted by their segment counts (`merge_frf`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal

from roadlab_core.errors import InvalidInput

DEFAULT_SEGMENT_S = 2.0  # Welch segment length [s]: 0.5 Hz resolution
DEFAULT_OVERLAP = 0.5  # fraction of a segment shared with the next
_SINGULAR = 1e-12  # lines whose drive power is below this fraction of the peak carry no estimate


@dataclass(frozen=True)
class FrfEstimate:
    """An H1 estimate and the spectral matrices it came from.

    frequency_hz : (F,) Hz
    h : (F, p, m) complex, response unit per drive unit (Y = H X)
    coherence : (F, p) multiple coherence of each response with all drives [0, 1]
    gxx : (F, m, m) complex drive cross-spectral matrix, drive unit^2 / Hz
    gyx : (F, p, m) complex response-drive cross spectra
    gyy : (F, p) response auto spectra, response unit^2 / Hz
    n_averages : segments averaged (summed over merged records)
    segment_length : samples per segment
    rate_hz : sample rate of the records
    """

    frequency_hz: NDArray[np.float64]
    h: NDArray[np.complex128]
    coherence: NDArray[np.float64]
    gxx: NDArray[np.complex128]
    gyx: NDArray[np.complex128]
    gyy: NDArray[np.float64]
    n_averages: int
    segment_length: int
    rate_hz: float

    @property
    def n_drives(self) -> int:
        return int(self.h.shape[2])

    @property
    def n_responses(self) -> int:
        return int(self.h.shape[1])

    def ordinary_coherence(self) -> NDArray[np.float64]:
        """(F, p, m) |G_yx|^2 / (G_xx G_yy) of each response with each drive alone."""
        gxx_diag = np.real(np.einsum("fii->fi", self.gxx))
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.abs(self.gyx) ** 2 / (self.gyy[:, :, None] * gxx_diag[:, None, :])
        return np.clip(np.nan_to_num(c), 0.0, 1.0)

    def partial_coherence(self) -> NDArray[np.float64]:
        """(F, p, m) coherence of each drive with each response, the other drives removed.

        From the inverse C of the spectral matrix of (x_1..x_m, y_a): |C_by|^2 / (C_bb C_yy).
        """
        f, p, m = self.h.shape
        out = np.zeros((f, p, m))
        for a in range(p):
            g = np.zeros((f, m + 1, m + 1), dtype=complex)
            g[:, :m, :m] = self.gxx
            g[:, m, :m] = self.gyx[:, a, :]
            g[:, :m, m] = np.conj(self.gyx[:, a, :])
            g[:, m, m] = self.gyy[:, a]
            ok = _usable_lines(self.gxx) & (self.gyy[:, a] > 0)
            c = np.zeros_like(g)
            c[ok] = np.linalg.pinv(g[ok], hermitian=True)
            diag = np.real(np.einsum("fii->fi", c))
            with np.errstate(divide="ignore", invalid="ignore"):
                pc = np.abs(c[:, :m, m]) ** 2 / (diag[:, :m] * diag[:, m : m + 1])
            out[:, a, :] = np.clip(np.nan_to_num(pc), 0.0, 1.0)
        return out

    def random_error(self) -> NDArray[np.float64]:
        """(F, p, m) normalised random error (one standard deviation) of |H| and of the phase [rad]; inf where undefined.

        eps_ab = sqrt(G_nn,a / (2 (n_d - m + 1) |H_ab|^2 G_bb.rest)), G_nn,a = (1 - gamma^2_a) G_yy,a the
        response's unexplained (noise) spectrum, G_bb.rest = 1 / (G_xx^-1)_bb drive b's spectrum with the
        other drives removed; equal to sqrt(1 - g^2) / (|g| sqrt(2 n_d)) with one drive.
        """
        dof = max(self.n_averages - self.n_drives + 1, 1)
        f, p, m = self.h.shape
        conditioned = np.zeros((f, m))
        ok = _usable_lines(self.gxx)
        if np.any(ok):
            inv_diag = np.real(np.einsum("fii->fi", np.linalg.pinv(self.gxx[ok], hermitian=True)))
            with np.errstate(divide="ignore"):
                conditioned[ok] = np.where(inv_diag > 0, 1.0 / inv_diag, 0.0)
        noise = np.clip(1.0 - self.coherence, 0.0, 1.0) * self.gyy  # (F, p)
        den = 2.0 * dof * np.abs(self.h) ** 2 * conditioned[:, None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            eps = np.sqrt(noise[:, :, None] / den)
        return np.where(den > 0, eps, np.inf)


def _usable_lines(gxx: NDArray[np.complex128]) -> NDArray[np.bool_]:
    power = np.real(np.einsum("fii->f", gxx))
    peak = float(power.max()) if power.size else 0.0
    return power > _SINGULAR * peak if peak > 0 else np.zeros(power.shape, dtype=bool)


def _as_channels(name: str, value: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] < 2 or arr.shape[1] < 1:
        raise InvalidInput(f"{name} must be an (N,) or (N, channels) array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{name} contains non-finite values")
    return arr


def frf_from_spectra(
    frequency_hz: NDArray[np.float64],
    gxx: NDArray[np.complex128],
    gyx: NDArray[np.complex128],
    gyy: NDArray[np.float64],
    n_averages: int,
    segment_length: int,
    rate_hz: float,
) -> FrfEstimate:
    """H1 and coherence of spectral matrices (Welch averages, or stored ones kept between runs)."""
    f, p, m = gyx.shape
    h = np.zeros((f, p, m), dtype=complex)
    coherence = np.zeros((f, p))
    ok = _usable_lines(gxx)
    if np.any(ok):
        # H G_xx = G_yx  <=>  G_xx^T H^T = G_yx^T; pinv keeps nearly collinear drives finite
        inv = np.linalg.pinv(gxx[ok], hermitian=True)
        h[ok] = gyx[ok] @ inv
        explained = np.real(np.einsum("fam,fmn,fan->fa", gyx[ok], inv, np.conj(gyx[ok])))
        with np.errstate(divide="ignore", invalid="ignore"):
            coherence[ok] = np.nan_to_num(explained / gyy[ok])
    return FrfEstimate(
        frequency_hz=frequency_hz,
        h=h,
        coherence=np.clip(coherence, 0.0, 1.0),
        gxx=gxx,
        gyx=gyx,
        gyy=gyy,
        n_averages=int(n_averages),
        segment_length=int(segment_length),
        rate_hz=float(rate_hz),
    )


def estimate_frf(
    drive: ArrayLike,
    response: ArrayLike,
    rate_hz: float,
    *,
    segment_s: float = DEFAULT_SEGMENT_S,
    overlap: float = DEFAULT_OVERLAP,
) -> FrfEstimate:
    """H1 estimate of `response` to `drive` with Hann-windowed, overlapped Welch averages.

    drive : (N,) or (N, m) drive signals (any unit); response : (N,) or (N, p), same N
    rate_hz : sample rate [Hz]; segment_s : segment length [s] (resolution 1 / segment_s);
    overlap : fraction in [0, 0.9]
    """
    x = _as_channels("drive", drive)
    y = _as_channels("response", response)
    if x.shape[0] != y.shape[0]:
        raise InvalidInput(
            f"drive and response need the same number of samples, got {x.shape[0]} and {y.shape[0]}"
        )
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise InvalidInput(f"rate_hz must be > 0, got {rate_hz!r}")
    if not (0.0 <= overlap <= 0.9):
        raise InvalidInput(f"overlap must be in [0, 0.9], got {overlap!r}")
    nperseg = int(round(segment_s * rate_hz))
    if not (math.isfinite(segment_s) and 8 <= nperseg <= x.shape[0]):
        raise InvalidInput(
            f"segment of {segment_s!r} s needs 8..{x.shape[0]} samples at {rate_hz:g} Hz (the record's length)"
        )
    m = x.shape[1]
    noverlap = int(round(overlap * nperseg))
    n_avg = 1 + (x.shape[0] - nperseg) // (nperseg - noverlap)
    kw = {"fs": rate_hz, "window": "hann", "nperseg": nperseg, "noverlap": noverlap, "detrend": "constant"}
    xt, yt = x.T, y.T
    # scipy: csd(a, b) = E[conj(A) B]; broadcasting gives every pair in one call
    freq, sxx = signal.csd(xt[None, :, :], xt[:, None, :], **kw)  # [i, j] = E[X_i conj(X_j)]
    _, syx = signal.csd(xt[None, :, :], yt[:, None, :], **kw)  # [a, b] = E[Y_a conj(X_b)]
    _, syy = signal.welch(yt, **kw)
    gxx = np.moveaxis(sxx, -1, 0).reshape(freq.size, m, m)
    gyx = np.moveaxis(syx, -1, 0)
    gyy = np.moveaxis(syy, -1, 0)
    return frf_from_spectra(freq, gxx, gyx, np.asarray(gyy, dtype=float), n_avg, nperseg, rate_hz)


def merge_frf(estimates: list[FrfEstimate]) -> FrfEstimate:
    """One estimate from several records' spectra, weighted by their segment counts."""
    if not estimates:
        raise InvalidInput("merge_frf needs at least one estimate")
    first = estimates[0]
    for e in estimates[1:]:
        if (
            e.h.shape != first.h.shape
            or e.rate_hz != first.rate_hz
            or e.segment_length != first.segment_length
        ):
            raise InvalidInput("FRF estimates to merge need the same channels, rate and segment length")
    n = sum(e.n_averages for e in estimates)
    w = [e.n_averages / n for e in estimates]
    gxx = sum(wi * e.gxx for wi, e in zip(w, estimates, strict=True))
    gyx = sum(wi * e.gyx for wi, e in zip(w, estimates, strict=True))
    gyy = sum(wi * e.gyy for wi, e in zip(w, estimates, strict=True))
    return frf_from_spectra(first.frequency_hz, gxx, gyx, gyy, n, first.segment_length, first.rate_hz)  # type: ignore[arg-type]
