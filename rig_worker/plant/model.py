"""Compiled equations of motion of the simulated rig and its fixed-step integrator.

State vector y (Y_SIZE = 20), per actuator i in (0 front, 1 rear) at offset 6 i:
    x [m] (actuator coordinate, 0 = retracted), v [m/s], p_A [Pa], p_B [Pa],
    x_v [1] spool opening (-1..1 = -10..10 V), w_v [1/s] spool velocity
then the motorcycle (deviations from static equilibrium) at offset 12:
    z_s [m] sprung heave, th [rad] pitch (nose up), z_u0, z_u1 [m] unsprung, then their rates.

Per actuator (Eq. 5-7 generalised to chamber pressures with dead volumes):
    M x''   = A_A p_A - A_B p_B - F_friction(v) - M g - F_tyre - F_stop
    p_A'    = beta / V_A(x) (Q_A - A_A v - Q_int),  V_A = V_0 + A_A x
    p_B'    = beta / V_B(x) (-Q_B + A_B v + Q_int), V_B = V_0 + A_B (stroke - x)
    x_v''   = w^2 (u / u_max - x_v) - 2 zeta w x_v'   (|x_v'| rate-limited)
with the four-land critically lapped valve Q = K_v x_v sqrt(dp) (regularised linear below
a small drop), laminar null leakage of the lands, cross-piston leakage Q_int = C (p_A - p_B).
Tyres push only (lift-off allowed); the bike is a pitch-plane 4-DOF model.

Integration: classical RK4 with `n_sub` sub-steps per loop tick, the valve command held
(zero-order hold) over the tick; pressures are kept >= 0 (cavitation floor) after each sub-step.
The compiled right-hand side reads the parameters unpacked once per run (`plant_constants`)
instead of indexing the parameter vector on every evaluation.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from rig_worker.plant.params import (
    P_AA,
    P_AB,
    P_BETA,
    P_BIKE,
    P_BV,
    P_CIL,
    P_CNULL,
    P_CS0,
    P_CS1,
    P_CSTOP,
    P_CT,
    P_DPLIN,
    P_FC,
    P_FS,
    P_G,
    P_IS,
    P_KS0,
    P_KS1,
    P_KSTOP,
    P_KT0,
    P_KT1,
    P_KV,
    P_LF,
    P_LR,
    P_MP,
    P_MS,
    P_MU0,
    P_MU1,
    P_PS,
    P_PT,
    P_RATE,
    P_STROKE,
    P_UMAX,
    P_V0,
    P_VEPS,
    P_VS,
    P_W0,
    P_W1,
    P_WV,
    P_ZV,
    PlantParams,
)

Y_X, Y_V, Y_PA, Y_PB, Y_XV, Y_WV = range(6)  # per-actuator offsets (add 6 i)
Y_BIKE = 12
Y_ZS, Y_TH, Y_ZU0, Y_ZU1 = 12, 13, 14, 15  # velocities at +4
Y_SIZE = 20


class CylinderConstants(NamedTuple):
    """One actuator's cylinder and moving mass (both actuators are the same), SI units as in `PlantParams`."""

    area_a_m2: float
    area_b_m2: float
    stroke_m: float
    dead_volume_m3: float
    min_volume_m3: float  # chamber volume floor, 0.1 x dead volume
    bulk_modulus_pa: float
    cross_leak_m3_s_pa: float
    moving_mass_kg: float
    moving_weight_n: float  # M g


class ValveConstants(NamedTuple):
    """The servo valve: ports, orifice law, null leakage and spool dynamics."""

    supply_pa: float
    tank_pa: float
    coefficient: float  # K_v [m^3/s/sqrt(Pa)]
    linear_dp_pa: float
    sqrt_linear_dp: float  # sqrt(linear_dp_pa) [sqrt(Pa)]
    null_leak_m3_s_pa: float
    spool_stiffness: float  # w_v^2 [1/s^2]
    spool_damping: float  # 2 zeta w_v [1/s]
    spool_rate_limit: float  # [1/s]
    output_max_v: float


class SealConstants(NamedTuple):
    """Seal friction (smooth Stribeck) and end stops."""

    friction_on: bool
    coulomb_n: float
    breakaway_excess_n: float  # F_s - F_c
    stribeck_m_s: float
    smoothing_sq_m2_s2: float  # v_eps^2
    viscous_n_s_m: float
    stop_stiffness_n_m: float
    stop_damping_n_s_m: float


class WheelConstants(NamedTuple):
    """One wheel of the motorcycle: static load, unsprung mass, suspension and tyre."""

    static_load_n: float
    unsprung_kg: float
    suspension_n_m: float
    suspension_n_s_m: float
    tyre_n_m: float


class BikeConstants(NamedTuple):
    """The pitch-plane motorcycle on the two actuators."""

    enabled: bool
    half_stroke_m: float  # tyre deflections are measured from mid-stroke
    sprung_kg: float
    pitch_inertia_kg_m2: float
    cg_to_front_m: float
    cg_to_rear_m: float
    tyre_damping_n_s_m: float
    front: WheelConstants
    rear: WheelConstants


class PlantConstants(NamedTuple):
    """The plant parameter vector unpacked once per run into scalars the compiled RHS keeps in registers.

    Built by `plant_constants(p)`. Derived values are computed with exactly the operations the
    equations used inline (e.g. `w_v * w_v`), so the RHS results are bit-identical to reading
    the vector on every evaluation.
    """

    cylinder: CylinderConstants
    valve: ValveConstants
    seals: SealConstants
    bike: BikeConstants


@njit(cache=True)
def plant_constants(p: np.ndarray) -> PlantConstants:
    """Unpack the plant parameter vector (P_SIZE,) (see `PlantParams.to_array`)."""
    cylinder = CylinderConstants(
        area_a_m2=p[P_AA],
        area_b_m2=p[P_AB],
        stroke_m=p[P_STROKE],
        dead_volume_m3=p[P_V0],
        min_volume_m3=0.1 * p[P_V0],
        bulk_modulus_pa=p[P_BETA],
        cross_leak_m3_s_pa=p[P_CIL],
        moving_mass_kg=p[P_MP],
        moving_weight_n=p[P_MP] * p[P_G],
    )
    wv = p[P_WV]
    valve = ValveConstants(
        supply_pa=p[P_PS],
        tank_pa=p[P_PT],
        coefficient=p[P_KV],
        linear_dp_pa=p[P_DPLIN],
        sqrt_linear_dp=np.sqrt(p[P_DPLIN]),
        null_leak_m3_s_pa=p[P_CNULL],
        spool_stiffness=wv * wv,
        spool_damping=2.0 * p[P_ZV] * wv,
        spool_rate_limit=p[P_RATE],
        output_max_v=p[P_UMAX],
    )
    seals = SealConstants(
        friction_on=not (p[P_FC] == 0.0 and p[P_BV] == 0.0),
        coulomb_n=p[P_FC],
        breakaway_excess_n=p[P_FS] - p[P_FC],
        stribeck_m_s=p[P_VS],
        smoothing_sq_m2_s2=p[P_VEPS] * p[P_VEPS],
        viscous_n_s_m=p[P_BV],
        stop_stiffness_n_m=p[P_KSTOP],
        stop_damping_n_s_m=p[P_CSTOP],
    )
    front = WheelConstants(
        static_load_n=p[P_W0],
        unsprung_kg=p[P_MU0],
        suspension_n_m=p[P_KS0],
        suspension_n_s_m=p[P_CS0],
        tyre_n_m=p[P_KT0],
    )
    rear = WheelConstants(
        static_load_n=p[P_W1],
        unsprung_kg=p[P_MU1],
        suspension_n_m=p[P_KS1],
        suspension_n_s_m=p[P_CS1],
        tyre_n_m=p[P_KT1],
    )
    bike = BikeConstants(
        enabled=p[P_BIKE] != 0.0,
        half_stroke_m=0.5 * p[P_STROKE],
        sprung_kg=p[P_MS],
        pitch_inertia_kg_m2=p[P_IS],
        cg_to_front_m=p[P_LF],
        cg_to_rear_m=p[P_LR],
        tyre_damping_n_s_m=p[P_CT],
        front=front,
        rear=rear,
    )
    return PlantConstants(cylinder=cylinder, valve=valve, seals=seals, bike=bike)


@njit(cache=True, inline="always")
def _ssqrt(dp: float, v: ValveConstants) -> float:
    """Signed orifice sqrt, linear (same value and slope-limited) for |dp| < linear_dp_pa."""
    if dp >= v.linear_dp_pa:
        return np.sqrt(dp)
    if dp <= -v.linear_dp_pa:
        return -np.sqrt(-dp)
    return dp / v.sqrt_linear_dp


@njit(cache=True, inline="always")
def _valve_flows(xv: float, pa: float, pb: float, v: ValveConstants) -> tuple[float, float]:
    """Flows into chamber A and out of chamber B [m^3/s] for spool opening xv (-1..1)."""
    ps, pt, cn = v.supply_pa, v.tank_pa, v.null_leak_m3_s_pa
    opening = v.coefficient * xv
    if xv >= 0.0:
        qa = opening * _ssqrt(ps - pa, v)
        qb = opening * _ssqrt(pb - pt, v)
    else:
        qa = opening * _ssqrt(pa - pt, v)
        qb = opening * _ssqrt(ps - pb, v)
    # laminar null leakage of the lands: P -> port -> T
    qa += cn * (ps - pa) - cn * (pa - pt)
    qb -= cn * (ps - pb) - cn * (pb - pt)
    return qa, qb


@njit(cache=True, inline="always")
def _friction(v: float, s: SealConstants) -> float:
    """Smooth Stribeck seal friction [N], opposing v.

    F = (F_c + (F_s - F_c) / (1 + (v / v_s)^2)) v / sqrt(v^2 + v_eps^2) + b v: the rational
    forms of the usual exp / tanh Stribeck curve (same shape, no transcendental calls).
    """
    if not s.friction_on:
        return 0.0
    r = v / s.stribeck_m_s
    level = s.coulomb_n + s.breakaway_excess_n / (1.0 + r * r)
    return level * v / np.sqrt(v * v + s.smoothing_sq_m2_s2) + s.viscous_n_s_m * v


@njit(cache=True, inline="always")
def _end_stop(x: float, v: float, stroke: float, s: SealConstants) -> float:
    """Upward force of the end stops [N] (positive below 0, negative above the stroke)."""
    k, c = s.stop_stiffness_n_m, s.stop_damping_n_s_m
    if x < 0.0:
        return max(0.0, -k * x - c * v)
    if x > stroke:
        return min(0.0, -k * (x - stroke) - c * v)
    return 0.0


@njit(cache=True, inline="always")
def _bike_rhs(y: np.ndarray, b: BikeConstants, dy: np.ndarray) -> tuple[float, float]:
    """Motorcycle part of dy (deviations from static equilibrium); returns the tyre forces front, rear [N]."""
    if not b.enabled:
        for j in range(8):
            dy[Y_BIKE + j] = 0.0
        return 0.0, 0.0
    zs, th, zu0, zu1 = y[Y_ZS], y[Y_TH], y[Y_ZU0], y[Y_ZU1]
    zsd, thd, zu0d, zu1d = y[Y_ZS + 4], y[Y_TH + 4], y[Y_ZU0 + 4], y[Y_ZU1 + 4]
    lf, lr, ct, front, rear = b.cg_to_front_m, b.cg_to_rear_m, b.tyre_damping_n_s_m, b.front, b.rear
    x0 = y[Y_X] - b.half_stroke_m
    x1 = y[6 + Y_X] - b.half_stroke_m
    tyre0 = max(0.0, front.static_load_n + front.tyre_n_m * (x0 - zu0) + ct * (y[Y_V] - zu0d))
    tyre1 = max(0.0, rear.static_load_n + rear.tyre_n_m * (x1 - zu1) + ct * (y[6 + Y_V] - zu1d))
    d0 = zu0 - (zs + lf * th)
    d1 = zu1 - (zs - lr * th)
    d0d = zu0d - (zsd + lf * thd)
    d1d = zu1d - (zsd - lr * thd)
    fs0 = front.suspension_n_m * d0 + front.suspension_n_s_m * d0d
    fs1 = rear.suspension_n_m * d1 + rear.suspension_n_s_m * d1d
    for j in range(4):
        dy[Y_BIKE + j] = y[Y_BIKE + 4 + j]
    dy[Y_ZS + 4] = (fs0 + fs1) / b.sprung_kg
    dy[Y_TH + 4] = (lf * fs0 - lr * fs1) / b.pitch_inertia_kg_m2
    dy[Y_ZU0 + 4] = (tyre0 - front.static_load_n - fs0) / front.unsprung_kg
    dy[Y_ZU1 + 4] = (tyre1 - rear.static_load_n - fs1) / rear.unsprung_kg
    return tyre0, tyre1


@njit(cache=True, inline="always")
def _actuator_rhs(
    y: np.ndarray, o: int, tyre_n: float, spool_target: float, c: PlantConstants, dy: np.ndarray
) -> None:
    """Actuator part of dy at state offset o; spool_target = u / u_max, the commanded opening."""
    x, v, pa, pb, xv, w = y[o + Y_X], y[o + Y_V], y[o + Y_PA], y[o + Y_PB], y[o + Y_XV], y[o + Y_WV]
    cyl, valve, seals = c.cylinder, c.valve, c.seals
    aa, ab, stroke = cyl.area_a_m2, cyl.area_b_m2, cyl.stroke_m
    friction, stop = _friction(v, seals), _end_stop(x, v, stroke, seals)
    force = aa * pa - ab * pb - friction - cyl.moving_weight_n - tyre_n + stop
    qa, qb = _valve_flows(xv, pa, pb, valve)
    qi = cyl.cross_leak_m3_s_pa * (pa - pb)
    va = max(cyl.dead_volume_m3 + aa * x, cyl.min_volume_m3)
    vb = max(cyl.dead_volume_m3 + ab * (stroke - x), cyl.min_volume_m3)
    dy[o + Y_X] = v
    dy[o + Y_V] = force / cyl.moving_mass_kg
    dy[o + Y_PA] = cyl.bulk_modulus_pa / va * (qa - aa * v - qi)
    dy[o + Y_PB] = cyl.bulk_modulus_pa / vb * (-qb + ab * v + qi)
    dy[o + Y_XV] = w
    acc = valve.spool_stiffness * (spool_target - xv) - valve.spool_damping * w
    rate = valve.spool_rate_limit
    if (w >= rate and acc > 0.0) or (w <= -rate and acc < 0.0):
        acc = 0.0
    dy[o + Y_WV] = acc


@njit(cache=True, inline="always")
def _rhs(y: np.ndarray, spool_target: tuple[float, float], c: PlantConstants, dy: np.ndarray) -> None:
    """dy = f(y); spool_target = applied valve commands / u_max per actuator (held over a tick)."""
    tyre0, tyre1 = _bike_rhs(y, c.bike, dy)
    _actuator_rhs(y, 0, tyre0, spool_target[0], c, dy)
    _actuator_rhs(y, 6, tyre1, spool_target[1], c, dy)


@njit(cache=True, inline="always")
def _rk4_tick(
    y: np.ndarray, uc: np.ndarray, c: PlantConstants, dt: float, n_sub: int, k: np.ndarray, ytmp: np.ndarray
) -> None:
    """Advance y in place by one loop tick dt with n_sub RK4 sub-steps; uc (2,) applied valve commands [V].

    k (4, Y_SIZE) and ytmp (Y_SIZE,) are scratch (stage derivatives, stage state).
    """
    h = dt / n_sub
    half_h = 0.5 * h
    sixth_h = h / 6.0
    rate = c.valve.spool_rate_limit
    u_max = c.valve.output_max_v
    target = (uc[0] / u_max, uc[1] / u_max)
    k1, k2, k3, k4 = k[0], k[1], k[2], k[3]
    for _ in range(n_sub):
        _rhs(y, target, c, k1)
        for j in range(Y_SIZE):
            ytmp[j] = y[j] + half_h * k1[j]
        _rhs(ytmp, target, c, k2)
        for j in range(Y_SIZE):
            ytmp[j] = y[j] + half_h * k2[j]
        _rhs(ytmp, target, c, k3)
        for j in range(Y_SIZE):
            ytmp[j] = y[j] + h * k3[j]
        _rhs(ytmp, target, c, k4)
        for j in range(Y_SIZE):
            y[j] += sixth_h * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        for o in (0, 6):
            y[o + Y_PA] = max(y[o + Y_PA], 0.0)
            y[o + Y_PB] = max(y[o + Y_PB], 0.0)
            y[o + Y_WV] = min(max(y[o + Y_WV], -rate), rate)


@njit(cache=True)
def _rhs_from_vector(y: np.ndarray, u_v: np.ndarray, p: np.ndarray, dy: np.ndarray) -> None:
    """`_rhs` for valve commands u_v (2,) [V] and the parameter vector p (P_SIZE,)."""
    _rhs(y, (u_v[0] / p[P_UMAX], u_v[1] / p[P_UMAX]), plant_constants(p), dy)


@njit(cache=True)
def _integrate_ticks(
    y: np.ndarray, u_v: np.ndarray, p: np.ndarray, dt: float, n_sub: int, out: np.ndarray
) -> None:
    """Compiled loop of `integrate_ticks`: out (N + 1, Y_SIZE) = y and the states after each tick."""
    c = plant_constants(p)
    k = np.zeros((4, Y_SIZE))
    ytmp = np.zeros(Y_SIZE)
    out[0] = y
    for n in range(u_v.shape[0]):
        _rk4_tick(y, u_v[n], c, dt, n_sub, k, ytmp)
        out[n + 1] = y


def rhs(y: np.ndarray, u_v: np.ndarray, params: PlantParams | np.ndarray) -> np.ndarray:
    """dy/dt (Y_SIZE,) at state y (Y_SIZE,) with valve commands u_v (2,) [V] (for solve_ivp and tests)."""
    p = params.to_array() if isinstance(params, PlantParams) else np.asarray(params, dtype=float)
    dy = np.zeros(Y_SIZE)
    _rhs_from_vector(np.asarray(y, dtype=float), np.asarray(u_v, dtype=float), p, dy)
    return dy


def integrate_ticks(
    y0: np.ndarray, u_v: np.ndarray, params: PlantParams, dt_s: float, n_sub: int
) -> np.ndarray:
    """Open-loop: states after each tick, (N+1, Y_SIZE), for commands u_v (N, 2) [V] held per tick."""
    if n_sub < 1:
        raise ValueError("n_sub must be >= 1")
    u = np.ascontiguousarray(u_v, dtype=float)
    out = np.empty((u.shape[0] + 1, Y_SIZE))
    _integrate_ticks(np.array(y0, dtype=float), u, params.to_array(), dt_s, n_sub, out)
    return out


def equilibrium_state(params: PlantParams, x0_m: tuple[float, float] | None = None) -> np.ndarray:
    """Static state: pistons at x0_m (default mid-stroke), at rest, carrying piston + bike weight.

    Chamber pressures balance the load with p_A + p_B = P_s (valve at null); the bike sits at
    its static equilibrium (all deviations 0). Returns (Y_SIZE,).
    """
    y = np.zeros(Y_SIZE)
    loads = params.static_tyre_loads_n()
    stroke = params.stroke_m
    for i in range(2):
        o = 6 * i
        x = stroke / 2 if x0_m is None else x0_m[i]
        load = params.moving_mass_kg * 9.81 + loads[i]
        # A_A p_A - A_B p_B = load and p_A + p_B = P_s
        ps = params.supply_pressure_pa
        pa = (load + params.area_b_m2 * ps) / (params.area_a_m2 + params.area_b_m2)
        y[o + Y_X] = x
        y[o + Y_PA] = pa
        y[o + Y_PB] = ps - pa
    if x0_m is not None and params.with_bike:
        # bike deviations follow the pistons so that the tyres keep their static load
        d = np.asarray(x0_m) - stroke / 2
        y[Y_ZU0], y[Y_ZU1] = d[0], d[1]
        arr = params.to_array()
        lf, lr = arr[P_LF], arr[P_LR]
        th = (d[0] - d[1]) / (lf + lr)
        y[Y_TH] = th
        y[Y_ZS] = d[0] - lf * th
    return y
