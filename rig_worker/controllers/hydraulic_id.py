"""Batch identification of a recorded run: each actuator's valve dynamics, I/O delay and f1, f2, f3.

Why: the on-line identifier (identifier.py) solves the filtered pressure equation

    y = s H P_m = f1 (s H G x_m) + f2 (H P_m) + f3 (H G q),   q = sqrt(P_s - sign(x_v) P_L) x_v

with the spool x_v from the DATASHEET valve model, and its f1, f3 are only as good as that model
(a 70 Hz valve modelled as 80 Hz puts them 70 % off). The regression's residual, however, is
smallest at the true valve, so the valve is identifiable from the same record: for a candidate
valve (natural frequency, damping, I/O delay in ticks) the regression is linear in f, its least
squares gives f and a residual, and the candidate that minimises the residual wins (variable
projection). The delay is an integer searched exhaustively; frequency and damping are
continuous, found by a bounded Nelder-Mead from the best point of a coarse grid.

The filters are those of the on-line identifier (`identifier.regression_filters`), discretised
the same way, so identified values can be given back to it (BacksteppingGains.valve_model_*).
The spool's rate limit and the orifice law's regularisation near null are not modelled.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import optimize, signal

from rig_worker.controllers.datasheet import RigDatasheet
from rig_worker.controllers.identifier import (
    REGRESSION_DISCRETISATION,
    SPOOL_DISCRETISATION,
    RegressionFilters,
    TransferFunction,
    regression_filters,
)
from rig_worker.controllers.spec import THETA_NAMES, valve_model_gains
from roadlab_core.wire.run_recording import ACTUATORS

DELAY_CANDIDATES_TICKS = (0, 1, 2, 3)
FREQ_BOUNDS_HZ = (30.0, 200.0)  # searched spool natural frequency
ZETA_BOUNDS = (0.3, 1.2)  # searched spool damping ratio
GRID_FREQS_HZ = (40.0, 60.0, 85.0, 120.0, 170.0)  # coarse start points (log-spaced over the bounds)
GRID_ZETAS = (0.45, 0.7, 1.0)
MIN_WINDOW_S = 0.5  # fewer fitted seconds than this cannot separate the valve from f1 and f3
NULL_FLOOR = 0.01  # the orifice's pressure drop is floored at this fraction of P_s, as on-line
MIN_RMS_VELOCITY_M_S = 1e-3  # below this filtered piston speed the record holds sensor noise, not flow


@dataclass(frozen=True)
class HydraulicIdentification:
    """What `identify_hydraulics` found, per actuator (front, rear).

    theta : (2, 3) f1, f2, f3 / nominal with the identified valve model
    valve_freq_hz, valve_zeta : (2,) the spool's natural frequency [Hz] and damping ratio
    io_delay_ticks : (2,) int, loop ticks between a command and the valve seeing it
    residual_rms : (2,) rms of the regression residual with the identified model [Pa/s]
    nominal_theta, nominal_residual_rms : the same with the datasheet valve model, for comparison
    delay_residual_rms : (2, len(DELAY_CANDIDATES_TICKS)) best residual for each delay [Pa/s]
    r2 : (2,) share of y's mean square the identified model explains (0.95-0.98 on healthy
        simulated runs, 0.89-0.95 on limit-cycling ones)
    valve_at_search_bound : (2,) bool, the valve came out on the edge of the searched box: the
        record breaks the model (e.g. a limit cycle that saturates the valve and its rate limit),
        do not use the result
    fitted_s : seconds of record in the regression (after the skipped start)
    """

    theta: NDArray[np.float64]
    valve_freq_hz: NDArray[np.float64]
    valve_zeta: NDArray[np.float64]
    io_delay_ticks: NDArray[np.int64]
    residual_rms: NDArray[np.float64]
    nominal_theta: NDArray[np.float64]
    nominal_residual_rms: NDArray[np.float64]
    delay_residual_rms: NDArray[np.float64]
    r2: NDArray[np.float64]
    valve_at_search_bound: NDArray[np.bool_]
    fitted_s: float

    def valve_model(self) -> dict[str, Any]:
        """One valve model for both actuators (same hardware): BacksteppingGains valve_model_* values."""
        return valve_model_gains(
            float(np.mean(self.valve_freq_hz)),
            float(np.mean(self.valve_zeta)),
            int(round(float(np.mean(self.io_delay_ticks)))),
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready, per actuator name."""
        return {
            name: {
                "valve_freq_hz": float(self.valve_freq_hz[i]),
                "valve_zeta": float(self.valve_zeta[i]),
                "io_delay_ticks": int(self.io_delay_ticks[i]),
                "theta": dict(zip(THETA_NAMES, map(float, self.theta[i]), strict=True)),
                "residual_rms_pa_s": float(self.residual_rms[i]),
                "r2": float(self.r2[i]),
                "valve_at_search_bound": bool(self.valve_at_search_bound[i]),
                "nominal_theta": dict(zip(THETA_NAMES, map(float, self.nominal_theta[i]), strict=True)),
                "nominal_residual_rms_pa_s": float(self.nominal_residual_rms[i]),
                "delay_residual_rms_pa_s": {
                    str(d): float(r)
                    for d, r in zip(DELAY_CANDIDATES_TICKS, self.delay_residual_rms[i], strict=True)
                },
            }
            for i, name in enumerate(ACTUATORS)
        }


def identify_hydraulics(
    x_m: NDArray[np.float64],
    p_a_pa: NDArray[np.float64],
    p_b_pa: NDArray[np.float64],
    u_v: NDArray[np.float64],
    dt_s: float,
    nominal: RigDatasheet,
    *,
    bandwidth_hz: float = 40.0,
    skip_s: float = 1.0,
) -> HydraulicIdentification:
    """Identify valve dynamics, I/O delay and f1, f2, f3 of both actuators from one recorded run.

    x_m : (N, 2) measured positions [m]; p_a_pa, p_b_pa : (N, 2) measured chamber pressures [Pa]
    u_v : (N, 2) valve commands as sent [V], the one of tick k computed from the measurements of tick k
    dt_s : loop period [s]
    nominal : the design model, a RigDatasheet (f_i,nominal, supply pressure, transducer lag; its
        valve model is the comparison)
    bandwidth_hz : of the regression's low-pass H [Hz]; skip_s : start of the record left out
        (fade-in, filter transients) [s]
    Raises ValueError on mismatched shapes, non-finite samples, a record too short or without excitation.
    """
    x, p_a, p_b, u = _validated(x_m, p_a_pa, p_b_pa, u_v, dt_s, bandwidth_hz, skip_s)
    start = int(round(skip_s / dt_s))
    filters = regression_filters(
        bandwidth_hz=bandwidth_hz,
        valve_freq_hz=nominal.valve_freq_hz,
        valve_zeta=nominal.valve_zeta,
        pressure_tau_s=nominal.pressure_tau_s,
    )
    p_load = p_a - p_b
    f_nominal = np.asarray(nominal.hydraulic_coefficients())
    y = _filter(filters.pressure_rate, p_load, dt_s)[start:]
    # the valve-free regressors, already scaled so that their coefficients are theta_1, theta_2
    known = np.stack(
        [
            _filter(filters.position_rate, x, dt_s)[start:] * f_nominal[0],
            _filter(filters.pressure, p_load, dt_s)[start:] * f_nominal[1],
        ],
        axis=-1,
    )
    nominal_model = (nominal.valve_freq_hz, nominal.valve_zeta, nominal.io_delay_ticks)
    per_actuator = []
    for i in range(2):
        fit = _ActuatorFit(
            y=y[:, i],
            known=known[:, i],
            u_v=u[:, i],
            p_load=p_load[:, i],
            nominal=nominal,
            bandwidth_hz=bandwidth_hz,
            dt_s=dt_s,
            start=start,
        )
        best = fit.search()
        per_actuator.append(
            (
                fit.theta(*best.model),
                *best.model,
                best.residual_rms,
                fit.theta(*nominal_model),
                fit.residual_rms(*nominal_model),
                best.by_delay,
                1.0 - (best.residual_rms / fit.y_scale) ** 2,
            )
        )
    columns = [np.asarray(c) for c in zip(*per_actuator, strict=True)]
    theta, freq, zeta, delay, residual, nominal_theta, nominal_residual, by_delay, r2 = columns
    return HydraulicIdentification(
        theta=theta,
        valve_freq_hz=freq,
        valve_zeta=zeta,
        io_delay_ticks=delay.astype(np.int64),
        residual_rms=residual,
        nominal_theta=nominal_theta,
        nominal_residual_rms=nominal_residual,
        delay_residual_rms=by_delay,
        r2=r2,
        valve_at_search_bound=_on_edge(freq, FREQ_BOUNDS_HZ) | _on_edge(zeta, ZETA_BOUNDS),
        fitted_s=(x.shape[0] - start) * dt_s,
    )


@dataclass(frozen=True)
class _Best:
    model: tuple[float, float, int]  # freq [Hz], zeta, delay [ticks]
    residual_rms: float
    by_delay: NDArray[np.float64]


class _ActuatorFit:
    """One actuator's regression with the valve-free part projected out once (variable projection)."""

    def __init__(
        self,
        *,
        y: NDArray[np.float64],
        known: NDArray[np.float64],
        u_v: NDArray[np.float64],
        p_load: NDArray[np.float64],
        nominal: RigDatasheet,
        bandwidth_hz: float,
        dt_s: float,
        start: int,
    ) -> None:
        self.y, self.known, self.u_v, self.p_load = y, known, u_v, p_load
        self.supply_pa = nominal.supply_pressure_pa
        self.f3_nominal = nominal.hydraulic_coefficients()[2]
        self.pressure_tau_s, self.bandwidth_hz = nominal.pressure_tau_s, bandwidth_hz
        self.dt_s, self.start = dt_s, start
        # the flow filter H G does not depend on the valve: discretise it once
        self.flow_filter = _discrete(self._filters(nominal.valve_freq_hz, nominal.valve_zeta).flow, dt_s)
        velocity_rms = float(np.sqrt(np.mean(known[:, 0] ** 2))) / abs(nominal.hydraulic_coefficients()[0])
        if not velocity_rms > MIN_RMS_VELOCITY_M_S:
            raise ValueError(
                f"the run does not excite the actuator: rms piston velocity {velocity_rms * 1e3:.3g} mm/s "
                f"(filtered), at least {MIN_RMS_VELOCITY_M_S * 1e3:g} mm/s needed"
            )
        q_known, r_known = np.linalg.qr(known)
        diag = np.abs(np.diag(r_known))
        if not np.min(diag) > 1e-9 * np.max(diag):
            raise ValueError(
                "the run does not excite the actuator: piston velocity and pressure are not independent"
            )
        # orthonormal columns kept apart for `_dot` (no BLAS in the search loop, see there)
        self.q_columns = [np.ascontiguousarray(q_known[:, j]) for j in range(q_known.shape[1])]
        self.y_perp = self._orthogonal(y)
        self.y_scale = float(np.sqrt(np.mean(y * y))) or 1.0

    def _orthogonal(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """v minus its projection on the valve-free regressors."""
        out = v.copy()
        for q in self.q_columns:
            out -= _dot(q, v) * q
        return out

    def _filters(self, freq_hz: float, zeta: float) -> RegressionFilters:
        return regression_filters(
            bandwidth_hz=self.bandwidth_hz,
            valve_freq_hz=freq_hz,
            valve_zeta=zeta,
            pressure_tau_s=self.pressure_tau_s,
        )

    def flow_regressor(self, freq_hz: float, zeta: float, delay: int) -> NDArray[np.float64]:
        """phi3 x f3,nominal for a candidate valve: the filtered orifice flow of the modelled spool."""
        # over tick k the valve holds the command sent `delay` ticks before; the ZOH model's output at
        # k is the opening after holding the previous input over the previous tick (in volts, as u)
        held = np.concatenate([np.zeros(delay), self.u_v[: self.u_v.size - delay]])
        spool = signal.lfilter(
            *_discrete(self._filters(freq_hz, zeta).spool, self.dt_s, SPOOL_DISCRETISATION), held
        )
        drop = np.where(spool >= 0.0, self.supply_pa - self.p_load, self.supply_pa + self.p_load)
        q = np.sqrt(np.maximum(drop, NULL_FLOOR * self.supply_pa)) * spool
        return signal.lfilter(*self.flow_filter, q)[self.start :] * self.f3_nominal

    def residual_rms(self, freq_hz: float, zeta: float, delay: int) -> float:
        """rms of y minus its least-squares fit [Pa/s], from the residuals orthogonal to the known regressors."""
        phi = self.flow_regressor(freq_hz, zeta, delay)
        phi_perp = self._orthogonal(phi)
        norm2 = _dot(phi_perp, phi_perp)
        explained = _dot(self.y_perp, phi_perp) ** 2 / norm2 if norm2 > 0 else 0.0
        return float(np.sqrt(max(_dot(self.y_perp, self.y_perp) - explained, 0.0) / self.y.size))

    def theta(self, freq_hz: float, zeta: float, delay: int) -> NDArray[np.float64]:
        a = np.column_stack([self.known, self.flow_regressor(freq_hz, zeta, delay)])
        return np.asarray(np.linalg.lstsq(a, self.y, rcond=None)[0], dtype=np.float64)

    def search(self) -> _Best:
        """Every delay; for each, the grid's best (log freq, zeta) refined by bounded Nelder-Mead."""
        bounds = [(np.log(FREQ_BOUNDS_HZ[0]), np.log(FREQ_BOUNDS_HZ[1])), ZETA_BOUNDS]
        grid = [(float(np.log(f)), z) for f in GRID_FREQS_HZ for z in GRID_ZETAS]
        found = []
        for delay in DELAY_CANDIDATES_TICKS:

            def cost(v: NDArray[np.float64], delay: int = delay) -> float:
                return self.residual_rms(float(np.exp(v[0])), float(v[1]), delay) / self.y_scale

            start = min(grid, key=lambda v: cost(np.asarray(v)))
            res = optimize.minimize(
                cost,
                np.asarray(start),
                method="Nelder-Mead",
                bounds=bounds,
                options={"xatol": 1e-4, "fatol": 1e-9, "maxiter": 300, "initial_simplex": _simplex(start)},
            )
            found.append((float(res.fun) * self.y_scale, (float(np.exp(res.x[0])), float(res.x[1]), delay)))
        by_delay = np.array([f[0] for f in found])
        residual, model = found[int(np.argmin(by_delay))]
        return _Best(model=model, residual_rms=residual, by_delay=by_delay)


def _on_edge(value: NDArray[np.float64], bounds: tuple[float, float]) -> NDArray[np.bool_]:
    return np.asarray((value <= bounds[0] * 1.005) | (value >= bounds[1] / 1.005), dtype=np.bool_)


def _simplex(start: tuple[float, float]) -> NDArray[np.float64]:
    """A start simplex a grid cell wide (log frequency step about 0.35, zeta step 0.15)."""
    f, z = start
    return np.array([[f, z], [f + 0.15, z], [f, z + 0.08]])


def _discrete(
    tf: TransferFunction, dt_s: float, method: str = REGRESSION_DISCRETISATION
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    b, a, _ = signal.cont2discrete(tf, dt_s, method=method)
    return np.ravel(b), np.ravel(a)


def _filter(tf: TransferFunction, x: NDArray[np.float64], dt_s: float) -> NDArray[np.float64]:
    return signal.lfilter(*_discrete(tf, dt_s), x, axis=0)


def _validated(
    x_m: NDArray[np.float64],
    p_a_pa: NDArray[np.float64],
    p_b_pa: NDArray[np.float64],
    u_v: NDArray[np.float64],
    dt_s: float,
    bandwidth_hz: float,
    skip_s: float,
) -> list[NDArray[np.float64]]:
    named = {"x_m": x_m, "p_a_pa": p_a_pa, "p_b_pa": p_b_pa, "u_v": u_v}
    arrays = [np.asarray(v, dtype=float) for v in named.values()]
    for name, a in zip(named, arrays, strict=True):
        if a.ndim != 2 or a.shape[1] != 2:
            raise ValueError(f"{name} must have shape (N, 2) (front, rear), got {a.shape}")
    shapes = {name: a.shape for name, a in zip(named, arrays, strict=True)}
    if len(set(shapes.values())) > 1:
        raise ValueError(f"x_m, p_a_pa, p_b_pa and u_v must have the same shape, got {shapes}")
    if not (np.isfinite(dt_s) and dt_s > 0):
        raise ValueError(f"dt_s must be a positive loop period [s], got {dt_s}")
    if not (np.isfinite(bandwidth_hz) and 0 < bandwidth_hz < 0.5 / dt_s):
        raise ValueError(
            f"bandwidth_hz must be in (0, {0.5 / dt_s:g}) Hz (below Nyquist), got {bandwidth_hz}"
        )
    if not (np.isfinite(skip_s) and skip_s >= 0):
        raise ValueError(f"skip_s must be >= 0 s, got {skip_s}")
    n = arrays[0].shape[0]
    fitted_s = n * dt_s - skip_s
    if fitted_s < MIN_WINDOW_S:
        raise ValueError(
            f"the record is too short: {n} samples ({n * dt_s:.3f} s) leave {max(fitted_s, 0.0):.3f} s after "
            f"skip_s = {skip_s} s; at least {MIN_WINDOW_S} s are needed"
        )
    for name, a in zip(named, arrays, strict=True):
        bad = ~np.isfinite(a)
        if bad.any():
            tick, actuator = np.argwhere(bad)[0]
            raise ValueError(f"{name} has non-finite samples (first at tick {tick}, actuator {actuator})")
    return arrays


def _dot(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """a . b by numpy's own pairwise sum: OpenBLAS threads its ddot on long vectors, and on a busy
    machine that took 20-30 ms per call instead of 20 us (the search makes thousands)."""
    return float(np.multiply(a, b).sum())
