"""Harmonic (Fourier) fits of a sampled acceleration: Eq. 1 of the paper (A_i cos + B_i sin).

Two methods, both returning a :class:`HarmonicFit` whose ``series`` is a
:class:`~roadlab_core.signal.harmonic.HarmonicSeries` (analytic derivatives and double integral):

* :func:`fit_fft_bins` - the baseline: the K largest FFT bins inside the band, then a joint
  least-squares fit of their cosine and sine coefficients. Frequencies sit on the 1/T grid.
* :func:`fit_estimated` - estimated, off-grid frequencies, greedy in the spirit of Newtonized
  orthogonal matching pursuit (NOMP, Mamandipoor, Ramasamy and Madhow 2016):

  1. pick the residual's largest peak on a zero-padded FFT (``oversample`` x finer grid) inside the band;
  2. refine that frequency by Newton's method on the residual's least-squares projection
     energy onto {cos w t, sin w t} (exact for a real tone, unlike the periodogram), evaluated
     with its first two w-derivatives from DTFT moments at a point in O(N) (golden-section
     search takes over when the curvature is not that of a maximum);
  3. re-fit all amplitudes jointly by least squares (normal equations of the sinusoid columns,
     updated incrementally: adding a frequency costs O(N K), not a new factorisation of N x 2K);
  4. every ``refine_every`` additions (and at the end) run cyclic refinement: each selected
     frequency in turn is re-refined against the residual with its own component added back,
     then all amplitudes are re-fitted jointly.

  R^2 after each added frequency is recorded (``r2_vs_k``) at no extra cost.

:func:`fit_to_target_r2` runs the greedy fit until R^2 reaches a target, giving the smallest K
(in greedy order) that does.

Times are taken relative to the first sample (``t0_s`` of the series) so the phases stay
well-conditioned for windows far from the record start. Inputs must be uniformly sampled.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Literal, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as spfft
from scipy import linalg
from threadpoolctl import ThreadpoolController

from roadlab_core.errors import InvalidInput
from roadlab_core.signal._dtft import _cos_sin_into, _projection_energy
from roadlab_core.signal.harmonic import HarmonicSeries

Method = Literal["estimated", "fft-bins"]
METHODS: tuple[str, ...] = ("estimated", "fft-bins")

# Tunables
DEFAULT_K = 72  # frequencies (144 coefficients), as in the paper
DEFAULT_OVERSAMPLE = 4  # zero-padding factor of the peak-search FFT
DEFAULT_REFINE_EVERY = 8  # cyclic refinement after this many additions
DEFAULT_NEWTON_STEPS = 3  # Newton iterations per frequency refinement
DEFAULT_CYCLIC_ROUNDS = 1  # passes over all frequencies per cyclic refinement
DEFAULT_FINAL_ROUNDS = 3  # cyclic passes after the last addition
UNIFORM_RTOL = 1e-6  # relative tolerance on the sample spacing for "uniformly sampled"
MIN_SEPARATION_BINS = 0.05  # refined frequencies stay this many FFT bins (1/T) apart (conditioning)


@dataclass(frozen=True)
class HarmonicFit:
    """A fitted harmonic series and its quality on the fitted window.

    series : the model, acceleration in the channel's unit; series.t0_s = time of the first sample (s)
    r2, rmse, mae : Eq. 4, 2, 3 on the fitted samples (rmse, mae in the channel's unit)
    method : "estimated" or "fft-bins"
    seconds : wall time of the fit, s
    r2_vs_k : (K,) float, R^2 after the first 1..K frequencies (greedy order, amplitudes re-fitted)
    n_samples, sample_rate_hz, band_hz : what was fitted (Hz)
    target_r2 : the R^2 the fit was asked to reach (fit_to_target_r2), else None
    """

    series: HarmonicSeries
    r2: float
    rmse: float
    mae: float
    method: str
    seconds: float
    r2_vs_k: NDArray[np.float64]
    n_samples: int
    sample_rate_hz: float
    band_hz: tuple[float, float]
    target_r2: float | None = None
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def k(self) -> int:
        return self.series.k

    @property
    def reached_target(self) -> bool | None:
        return None if self.target_r2 is None else bool(self.r2 >= self.target_r2)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe summary: metrics, frequencies (Hz), coefficients, R^2 vs K, parameters."""
        return {
            "method": self.method,
            "k": self.k,
            "r2": self.r2,
            "rmse": self.rmse,
            "mae": self.mae,
            "seconds": self.seconds,
            "frequencies_hz": self.series.frequencies_hz.tolist(),
            "cos": self.series.cos.tolist(),
            "sin": self.series.sin.tolist(),
            "t0_s": self.series.t0_s,
            "r2_vs_k": self.r2_vs_k.tolist(),
            "n_samples": self.n_samples,
            "sample_rate_hz": self.sample_rate_hz,
            "band_hz": list(self.band_hz),
            "target_r2": self.target_r2,
            "params": dict(self.params),
        }


# ---------------------------------------------------------------------------- public API

_F = TypeVar("_F", bound=Callable[..., Any])
_threadpools: ThreadpoolController | None = None


def single_threaded_blas(fn: _F) -> _F:
    """Run fn with BLAS limited to one thread.

    The fits multiply thin matrices (2K x N by N x 2); multi-threaded BLAS only adds
    synchronisation there and, on a loaded machine, slows a fit down several-fold. One thread
    per fit also lets the server run several fits side by side.
    """

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        global _threadpools
        if _threadpools is None:
            _threadpools = ThreadpoolController()
        with _threadpools.limit(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


def fit_harmonics(
    t: ArrayLike,
    y: ArrayLike,
    k: int = DEFAULT_K,
    *,
    method: str = "estimated",
    band_hz: tuple[float, float] | None = None,
    **options: Any,
) -> HarmonicFit:
    """Dispatch to :func:`fit_estimated` or :func:`fit_fft_bins` by ``method`` name."""
    if method == "estimated":
        return fit_estimated(t, y, k, band_hz=band_hz, **options)
    if method == "fft-bins":
        return fit_fft_bins(t, y, k, band_hz=band_hz)
    raise InvalidInput(f"unknown fit method {method!r}; use one of {', '.join(METHODS)}")


@single_threaded_blas
def fit_fft_bins(
    t: ArrayLike, y: ArrayLike, k: int = DEFAULT_K, *, band_hz: tuple[float, float] | None = None
) -> HarmonicFit:
    """Baseline: the k largest FFT bins (grid 1/T) inside the band, amplitudes by joint least squares.

    t : (N,) float, s, uniform; y : (N,) float, channel unit; k >= 1 with 2k + 1 <= N.
    band_hz : (low, high) Hz, default (1/T, Nyquist - 1/T).
    """
    started = time.perf_counter()
    tt, yy, fs, band = _validated(t, y, k, band_hz)
    n = yy.size
    freqs = np.fft.rfftfreq(n, d=1.0 / fs)
    spectrum = np.abs(np.fft.rfft(yy))
    inside = np.flatnonzero((freqs >= band[0]) & (freqs <= band[1]) & (freqs > 0) & (freqs < fs / 2))
    if inside.size < k:
        raise InvalidInput(
            f"the band {band[0]:g}..{band[1]:g} Hz holds only {inside.size} FFT bins of a {n / fs:g} s window; "
            f"{k} frequencies were asked for"
        )
    chosen = inside[np.argsort(spectrum[inside])[::-1][:k]]
    ls = _IncrementalLeastSquares(tt, yy, k)
    r2_vs_k = np.empty(k)
    for i, j in enumerate(chosen):
        ls.append(2.0 * np.pi * freqs[j])
        ls.solve()
        r2_vs_k[i] = ls.r2()
    return _finish(
        ls,
        t0_s=float(np.asarray(t, dtype=float)[0]),
        fs=fs,
        band=band,
        method="fft-bins",
        started=started,
        r2_vs_k=r2_vs_k,
        params={},
    )


@single_threaded_blas
def fit_estimated(
    t: ArrayLike,
    y: ArrayLike,
    k: int = DEFAULT_K,
    *,
    band_hz: tuple[float, float] | None = None,
    oversample: int = DEFAULT_OVERSAMPLE,
    refine_every: int = DEFAULT_REFINE_EVERY,
    cyclic_rounds: int = DEFAULT_CYCLIC_ROUNDS,
    final_rounds: int = DEFAULT_FINAL_ROUNDS,
    newton_steps: int = DEFAULT_NEWTON_STEPS,
    stop_at_r2: float | None = None,
) -> HarmonicFit:
    """Greedy estimated-frequency fit (NOMP-style; see the module docstring).

    t : (N,) float, s, uniform; y : (N,) float, channel unit; k : number of frequencies, 2k + 1 <= N.
    band_hz : (low, high) Hz the frequencies are constrained to; default (1/T, Nyquist - 1/T).
    oversample : zero-padding factor of the peak search (>= 1).
    refine_every : cyclic refinement after every this many additions (0: only at the end).
    cyclic_rounds / final_rounds : passes over all frequencies per refinement / after the last addition.
    newton_steps : Newton iterations per single-frequency refinement.
    stop_at_r2 : stop adding frequencies as soon as R^2 reaches this value (see fit_to_target_r2).
    """
    started = time.perf_counter()
    tt, yy, fs, band = _validated(t, y, k, band_hz)
    if oversample < 1 or refine_every < 0 or cyclic_rounds < 0 or final_rounds < 0 or newton_steps < 0:
        raise InvalidInput("oversample must be >= 1 and refine_every, rounds and newton_steps >= 0")
    n = yy.size
    resolvable = int(np.floor(2.0 * (band[1] - band[0]) * n / fs + 1e-9)) + 1
    if k > resolvable:
        raise InvalidInput(
            f"{k} frequencies cannot be resolved in {band[0]:g}..{band[1]:g} Hz over {n / fs:g} s: "
            f"at most 2 x bandwidth x duration + 1 = {resolvable} (spacing half an FFT bin)"
        )
    n_fft = spfft.next_fast_len(int(oversample) * n, real=True)
    grid_hz = np.asarray(np.fft.rfftfreq(n_fft, d=1.0 / fs), dtype=float)
    in_band = np.flatnonzero((grid_hz >= band[0]) & (grid_hz <= band[1]))
    if in_band.size == 0:
        raise InvalidInput(f"the band {band[0]:g}..{band[1]:g} Hz holds no frequency of the search grid")
    w_lo, w_hi = 2.0 * np.pi * band[0], 2.0 * np.pi * band[1]
    grid_step_w = 2.0 * np.pi * fs / n_fft
    refiner = _Refiner(
        tt,
        w_lo,
        w_hi,
        max_step_w=grid_step_w,
        newton_steps=newton_steps,
        min_separation_w=2.0 * np.pi * MIN_SEPARATION_BINS * fs / n,
    )

    ls = _IncrementalLeastSquares(tt, yy, k)
    residual = yy.copy()
    r2_vs_k: list[float] = []
    for added in range(1, k + 1):
        spectrum = np.abs(spfft.rfft(residual, n=n_fft)[in_band])
        ls.append(_next_frequency(refiner, residual, spectrum, 2.0 * np.pi * grid_hz[in_band], ls.omegas))
        ls.solve()
        residual = ls.residual()
        if refine_every and added % refine_every == 0 and added < k:
            for _ in range(cyclic_rounds):
                residual = _cyclic_refinement(ls, refiner, residual)
        r2_vs_k.append(1.0 - float(residual @ residual) / ls.ss_tot if ls.ss_tot > 0 else 1.0)
        if stop_at_r2 is not None and r2_vs_k[-1] >= stop_at_r2:
            break
    for _ in range(final_rounds):
        residual = _cyclic_refinement(ls, refiner, residual)
    r2_curve = np.asarray(r2_vs_k, dtype=float)
    if r2_curve.size:
        r2_curve[-1] = ls.r2()
    params = {
        "oversample": int(oversample),
        "refine_every": int(refine_every),
        "cyclic_rounds": int(cyclic_rounds),
        "final_rounds": int(final_rounds),
        "newton_steps": int(newton_steps),
    }
    return _finish(
        ls,
        t0_s=float(np.asarray(t, dtype=float)[0]),
        fs=fs,
        band=band,
        method="estimated",
        started=started,
        r2_vs_k=r2_curve,
        params=params,
    )


@single_threaded_blas
def fit_to_target_r2(
    t: ArrayLike,
    y: ArrayLike,
    target_r2: float,
    k_max: int,
    *,
    band_hz: tuple[float, float] | None = None,
    **options: Any,
) -> HarmonicFit:
    """The estimated-frequency fit with the smallest K (greedy order, K <= k_max) whose R^2 >= target_r2.

    If k_max frequencies do not reach the target, the k_max fit is returned; check
    ``fit.reached_target``. 0 < target_r2 < 1.
    """
    if not 0.0 < target_r2 < 1.0:
        raise InvalidInput(f"target R^2 must lie in (0, 1), got {target_r2!r}")
    fit = fit_estimated(t, y, k_max, band_hz=band_hz, stop_at_r2=target_r2, **options)
    return replace(fit, target_r2=float(target_r2))


def metrics(y: ArrayLike, fitted: ArrayLike) -> tuple[float, float, float]:
    """(R^2, RMSE, MAE) of Eq. 4, 2, 3; y, fitted : (N,) float in the same unit."""
    a = np.asarray(y, dtype=float)
    e = a - np.asarray(fitted, dtype=float)
    ss_tot = float(np.sum((a - a.mean()) ** 2))
    ss_res = float(e @ e)
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else (1.0 if ss_res == 0 else 0.0)
    return r2, float(np.sqrt(ss_res / a.size)), float(np.mean(np.abs(e)))


# ---------------------------------------------------------------------------- internals


class _IncrementalLeastSquares:
    """Joint least squares on sinusoid columns [cos(w_j t), sin(w_j t)], j < K, by normal equations.

    Columns are stored row-wise in ``basis`` (2K_max, N); the Gram matrix G = basis basis^T
    and b = basis y are kept up to date column pair by column pair (O(N K) per change).
    """

    def __init__(self, tt: NDArray[np.float64], y: NDArray[np.float64], k_max: int) -> None:
        self.tt = tt
        self.dt = float(tt[-1] / (tt.size - 1))  # columns are built on the uniform grid n * dt
        self.y = y
        self.ss_tot = float(np.sum((y - y.mean()) ** 2))
        self.basis = np.empty((2 * k_max, tt.size))
        self.gram = np.zeros((2 * k_max, 2 * k_max))
        self.rhs = np.zeros(2 * k_max)
        self.omegas_buf = np.zeros(k_max)
        self.count = 0
        self.coef = np.zeros(0)

    @property
    def omegas(self) -> NDArray[np.float64]:
        return self.omegas_buf[: self.count]

    def append(self, w: float) -> None:
        self.count += 1
        self.set_omega(self.count - 1, w)

    def set_basis(self, j: int, w: float) -> NDArray[np.float64]:
        """Replace column pair j by frequency w (rad/s) without touching the Gram matrix; returns the pair."""
        _cos_sin_into(w, self.dt, self.basis[2 * j], self.basis[2 * j + 1])
        self.omegas_buf[j] = w
        return self.basis[2 * j : 2 * j + 2]

    def rebuild_gram(self) -> None:
        m = 2 * self.count
        self.gram[:m, :m] = self.basis[:m] @ self.basis[:m].T
        self.rhs[:m] = self.basis[:m] @ self.y

    def set_omega(self, j: int, w: float) -> None:
        m = 2 * self.count
        self.set_basis(j, w)
        cross = self.basis[:m] @ self.basis[2 * j : 2 * j + 2].T  # (m, 2)
        self.gram[:m, 2 * j : 2 * j + 2] = cross
        self.gram[2 * j : 2 * j + 2, :m] = cross.T
        self.rhs[2 * j : 2 * j + 2] = self.basis[2 * j : 2 * j + 2] @ self.y

    def solve(self) -> NDArray[np.float64]:
        m = 2 * self.count
        g, b = self.gram[:m, :m], self.rhs[:m]
        try:
            self.coef = linalg.cho_solve(linalg.cho_factor(g, check_finite=False), b, check_finite=False)
        except linalg.LinAlgError:  # nearly coincident frequencies: fall back to the SVD solution
            self.coef = linalg.lstsq(self.basis[:m].T, self.y, check_finite=False)[0]
        return self.coef

    def component(self, j: int) -> NDArray[np.float64]:
        return self.coef[2 * j] * self.basis[2 * j] + self.coef[2 * j + 1] * self.basis[2 * j + 1]

    def residual(self) -> NDArray[np.float64]:
        return self.y - self.coef @ self.basis[: 2 * self.count]

    def r2(self) -> float:
        r = self.residual()
        return 1.0 - float(r @ r) / self.ss_tot if self.ss_tot > 0 else 1.0

    def polish(self) -> None:
        """One step of iterative refinement of the normal-equation solution (removes Gram rounding)."""
        m = 2 * self.count
        if m:
            correction = self.basis[:m] @ self.residual()
            try:
                self.coef = self.coef + linalg.cho_solve(
                    linalg.cho_factor(self.gram[:m, :m], check_finite=False), correction, check_finite=False
                )
            except linalg.LinAlgError:
                self.coef = linalg.lstsq(self.basis[:m].T, self.y, check_finite=False, lapack_driver="gelsy")[
                    0
                ]


class _Refiner:
    """Single-frequency refinement: maximise |R(w)|^2, R(w) = sum_n r_n exp(-i w t_n), inside the band."""

    def __init__(
        self,
        tt: NDArray[np.float64],
        w_lo: float,
        w_hi: float,
        *,
        max_step_w: float,
        newton_steps: int,
        min_separation_w: float,
    ) -> None:
        self.dt = float(tt[-1] / (tt.size - 1)) if tt.size > 1 else 1.0
        self.w_lo, self.w_hi = w_lo, w_hi
        self.max_step_w = max_step_w
        self.newton_steps = newton_steps
        self.min_separation_w = min_separation_w

    def power(self, r: NDArray[np.float64], w: float) -> float:
        """Least-squares projection energy of r onto span{cos w t, sin w t} (the exact single-tone objective)."""
        return _projection_energy(r, w, self.dt)[0]

    def refine(self, r: NDArray[np.float64], w: float, others: NDArray[np.float64]) -> float:
        """Newton on the projection energy E(w) of r, from w (rad/s); golden section where E is not concave.

        E(w) = v^T M^-1 v with v = (sum r cos, sum r sin) and M the 2x2 Gram matrix of the pair,
        so a real tone's own negative-frequency image does not bias the estimate (as it does
        for the plain periodogram).
        """
        start = w
        for _ in range(self.newton_steps):
            _, g, h = _projection_energy(r, w, self.dt)
            if h >= 0.0:  # not in a maximum's basin: bracket and search instead
                w = self._golden(r, w)
                break
            step = min(max(-g / h, -self.max_step_w), self.max_step_w)
            w = min(max(w + step, self.w_lo), self.w_hi)
            if abs(step) < 1e-10 * max(abs(w), 1.0):
                break
        if others.size and np.min(np.abs(others - w)) < self.min_separation_w:
            return start  # refinement ran into another selected frequency: keep the start
        if w != start and self.power(r, w) < self.power(r, start):
            return start  # a Newton overshoot: never accept a worse frequency (keeps the fit monotone)
        return w

    def _golden(self, r: NDArray[np.float64], w: float, iterations: int = 20) -> float:
        a = max(self.w_lo, w - self.max_step_w)
        b = min(self.w_hi, w + self.max_step_w)
        ratio = (np.sqrt(5.0) - 1.0) / 2.0
        c, d = b - ratio * (b - a), a + ratio * (b - a)
        pc, pd = self.power(r, c), self.power(r, d)
        for _ in range(iterations):
            if pc > pd:
                b, d, pd = d, c, pc
                c = b - ratio * (b - a)
                pc = self.power(r, c)
            else:
                a, c, pc = c, d, pd
                d = a + ratio * (b - a)
                pd = self.power(r, d)
        best = 0.5 * (a + b)
        return best if self.power(r, best) >= self.power(r, w) else w


def _next_frequency(
    refiner: _Refiner,
    residual: NDArray[np.float64],
    spectrum: NDArray[np.float64],
    grid_w: NDArray[np.float64],
    chosen_w: NDArray[np.float64],
    candidates: int = 8,
) -> float:
    """The refined frequency (rad/s) of the largest residual peak that is not on top of a chosen one.

    Peaks are tried largest first among the ``candidates`` largest grid values; one whose
    refined frequency lies within the minimum separation of a chosen frequency would make the
    normal equations singular, so the next peak is taken instead.
    """
    top = np.argsort(spectrum)[::-1][:candidates]
    for j in top:
        w = refiner.refine(residual, float(grid_w[j]), others=chosen_w)
        if not chosen_w.size or np.min(np.abs(chosen_w - w)) >= refiner.min_separation_w:
            return w
    return float(grid_w[top[0]])


def _cyclic_refinement(
    ls: _IncrementalLeastSquares, refiner: _Refiner, residual: NDArray[np.float64]
) -> NDArray[np.float64]:
    """One Gauss-Seidel pass: re-refine every frequency against the residual plus its own component.

    Each component's amplitude is updated by its own 2x2 projection as it moves (so the next
    frequency sees an up-to-date residual); afterwards the Gram matrix is rebuilt once and all
    amplitudes are re-fitted jointly.
    """
    r = residual
    moved = False
    for j in range(ls.count):
        own = ls.component(j)
        r_j = r + own
        others = np.delete(ls.omegas, j)
        w_new = refiner.refine(r_j, float(ls.omegas_buf[j]), others=others)
        if w_new != ls.omegas_buf[j]:
            moved = True
            pair = ls.set_basis(j, w_new)
            ls.coef[2 * j : 2 * j + 2] = np.linalg.solve(pair @ pair.T, pair @ r_j)
            own = ls.component(j)
        r = r_j - own
    if moved:
        ls.rebuild_gram()
    ls.solve()
    return ls.residual()


def _finish(
    ls: _IncrementalLeastSquares,
    *,
    t0_s: float,
    fs: float,
    band: tuple[float, float],
    method: str,
    started: float,
    r2_vs_k: NDArray[np.float64],
    params: dict[str, Any],
) -> HarmonicFit:
    ls.polish()
    fitted = ls.y - ls.residual()
    r2, rmse, mae = metrics(ls.y, fitted)
    if r2_vs_k.size:
        r2_vs_k = r2_vs_k.copy()
        r2_vs_k[-1] = r2
    order = np.argsort(ls.omegas)
    coef = ls.coef.reshape(-1, 2)[order]
    series = HarmonicSeries(ls.omegas[order] / (2.0 * np.pi), coef[:, 0].copy(), coef[:, 1].copy(), t0_s=t0_s)
    return HarmonicFit(
        series=series,
        r2=r2,
        rmse=rmse,
        mae=mae,
        method=method,
        seconds=time.perf_counter() - started,
        r2_vs_k=r2_vs_k,
        n_samples=int(ls.y.size),
        sample_rate_hz=fs,
        band_hz=band,
        params=params,
    )


def _validated(
    t: ArrayLike, y: ArrayLike, k: int, band_hz: tuple[float, float] | None
) -> tuple[NDArray[np.float64], NDArray[np.float64], float, tuple[float, float]]:
    """(t - t[0], y, sample rate Hz, band Hz) after checking shapes, sampling, K and band."""
    try:
        tt = np.asarray(t, dtype=float)
        yy = np.asarray(y, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"t and y must be numeric arrays: {exc}") from exc
    if tt.ndim != 1 or yy.shape != tt.shape:
        raise InvalidInput(f"t and y must be 1-D arrays of equal length, got {tt.shape} and {yy.shape}")
    if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(yy))):
        raise InvalidInput("t and y must be finite (no NaN or inf)")
    n = tt.size
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
        raise InvalidInput(f"the number of frequencies must be a positive integer, got {k!r}")
    if 2 * k + 1 > n:
        raise InvalidInput(
            f"{k} frequencies need at least 2K+1 = {2 * k + 1} samples (K <= N/2), the window has {n}"
        )
    dt = np.diff(tt)
    step = float(np.median(dt))
    if not step > 0 or np.max(np.abs(dt - step)) > UNIFORM_RTOL * step + 1e-12:
        raise InvalidInput("t must be uniformly sampled and increasing (resample the record first)")
    fs = 1.0 / step
    duration = n * step
    nyquist = fs / 2.0
    band = (
        (1.0 / duration, nyquist - 1.0 / duration)
        if band_hz is None
        else (float(band_hz[0]), float(band_hz[1]))
    )
    if not (np.isfinite(band[0]) and np.isfinite(band[1]) and 0.0 < band[0] < band[1]):
        raise InvalidInput(f"band must satisfy 0 < low < high, got {band[0]:g}..{band[1]:g} Hz")
    if band[1] >= nyquist:
        raise InvalidInput(f"band {band[0]:g}..{band[1]:g} Hz reaches the Nyquist frequency {nyquist:g} Hz")
    return tt - tt[0], yy, fs, band
