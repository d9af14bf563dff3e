"""Compiled equations of motion of the simulated rig and its fixed-step integrator.

State vector y (Y_SIZE = 25), per actuator i in (0 front, 1 rear) at offset 6 i:
    x [m] (actuator coordinate, 0 = retracted), v [m/s], p_A [Pa], p_B [Pa],
    x_v [1] spool opening (-1..1 = -10..10 V), w_v [1/s] spool velocity
then the motorcycle (deviations from static equilibrium) at offset 12:
    z_s [m] sprung heave, th [rad] pitch (nose up), z_u0, z_u1 [m] unsprung, then their rates;
then the wheel pans at 20: e_0, e_1 [m] (pan minus rod, from the touching point of the rod-end joint
on the compression side), then their rates; then the supply pressure p_s [Pa] at 24.

Wheel pan (structural_mode_hz > 0): the pan (platform mass) sits on the rod end through a spring k
(pan mode k = m_pan (2 pi f)^2 with the piston held) and damping, with a free play (backlash) of
the joint: no force while 0 <= e <= gap. The piston moves alone in the cylinder; the tyre stands on
the pan at x + e - e_static (e_static: the joint's static compression). The position sensor
reads the piston. Shared supply (pump_flow_m3_s > 0): both valves draw from one P line,
    C(p_s) p_s' = Q_pump(p_s) - sum_i Q_P,i,  C = V_gas / (n p_s) + C_line,  V_gas = V_0 (p_0 / p_s)^(1/n)
with a pressure-compensated pump Q_pump = Q_max clip((p_set - p_s) / band, 0, 1): simultaneous
demand droops the pressure both valves see.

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
    MAX_DELAY_TICKS,
    P_AA,
    P_AB,
    P_ACCP0,
    P_ACCV,
    P_BETA,
    P_BIAS,
    P_BIKE,
    P_BV,
    P_CIL,
    P_CLINE,
    P_CNULL,
    P_CPAN,
    P_CS0,
    P_CS1,
    P_CSTOP,
    P_CT,
    P_DFRAC,
    P_DPLIN,
    P_DRIFT,
    P_DRIFT_W,
    P_ES0,
    P_ES1,
    P_FC,
    P_FS,
    P_G,
    P_GAP,
    P_GASN,
    P_HOSE_C,
    P_HYST,
    P_IS,
    P_KPAN,
    P_KS0,
    P_KS1,
    P_KSTOP,
    P_KT0,
    P_KT1,
    P_KV,
    P_LF,
    P_LR,
    P_MPAN,
    P_MPIST,
    P_MS,
    P_MU0,
    P_MU1,
    P_PBAND,
    P_PS,
    P_PT,
    P_QPUMP,
    P_RATE,
    P_STROKE,
    P_THRESH,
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
Y_PAN = 20  # e_0, e_1 then their rates at +2
Y_SUP = 24
Y_SIZE = 25

# Plant-side I/O state, rows of the (IO_ROWS, 2) array the loop keeps per actuator (column): rows
# 0..MAX_DELAY_TICKS are the I/O delay line of commands [V] (row 0 is applied now), then the valve's
# input stage (hysteresis play, threshold stage, the spool target of the last tick) and the piston's
# recent positions and velocities (newest first) for the position sensor's latency.
IO_PLAY = MAX_DELAY_TICKS + 1
IO_STICK = IO_PLAY + 1
IO_TARGET = IO_PLAY + 2
IO_HIST_N = MAX_DELAY_TICKS + 2
IO_XHIST = IO_PLAY + 3
IO_VHIST = IO_XHIST + IO_HIST_N
IO_ROWS = IO_VHIST + IO_HIST_N


class CylinderConstants(NamedTuple):
    """One actuator's cylinder and moving mass (both actuators are the same), SI units as in `PlantParams`."""

    area_a_m2: float
    area_b_m2: float
    stroke_m: float
    dead_volume_m3: float
    min_volume_m3: float  # chamber volume floor, 0.1 x dead volume
    bulk_modulus_pa: float
    inverse_bulk_modulus: float  # 1 / beta [1/Pa]
    hose_compliance_m3_pa: float  # hose volume / hose bulk modulus per side [m^3/Pa]
    cross_leak_m3_s_pa: float
    moving_mass_kg: float  # what moves with the piston: piston alone when the pan has its own mode
    moving_weight_n: float  # M g


class StructureConstants(NamedTuple):
    """The wheel pans on their rod-end connections (both actuators the same)."""

    enabled: bool  # False: the pan is rigid on the rod (its mass in the cylinder's moving mass)
    pan_mass_kg: float
    pan_weight_n: float
    stiffness_n_m: float
    damping_n_s_m: float
    backlash_m: float
    static_e0_m: float  # static compression of the joint, front / rear (negative)
    static_e1_m: float


class SupplyConstants(NamedTuple):
    """The one hydraulic supply of both valves: pump flow limit, accumulator, P-line compliance."""

    shared: bool  # False: an ideal supply at ValveConstants.supply_pa
    pump_flow_m3_s: float
    pump_gain_m3_s_pa: float  # Q_max / band
    setting_pa: float  # the pump's compensator setting (= supply_pa)
    gas_volume_m3: float  # at pre-charge
    precharge_pa: float
    inverse_gas_exponent: float  # 1 / n
    gas_exponent: float
    line_compliance_m3_pa: float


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
    null_bias: float  # spool opening at zero command [1]
    null_drift: float  # amplitude of its slow drift [1]
    null_drift_w: float  # 2 pi / drift period [rad/s]
    threshold: float  # input change the spool needs to move again [1]
    hysteresis: float  # width of the input play [1]
    delay_fraction: float  # fractional part of the I/O delay [loop ticks]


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
    structure: StructureConstants
    supply: SupplyConstants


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
        inverse_bulk_modulus=1.0 / p[P_BETA],
        hose_compliance_m3_pa=p[P_HOSE_C],
        cross_leak_m3_s_pa=p[P_CIL],
        moving_mass_kg=p[P_MPIST],
        moving_weight_n=p[P_MPIST] * p[P_G],
    )
    structure = StructureConstants(
        enabled=p[P_KPAN] > 0.0,
        pan_mass_kg=p[P_MPAN],
        pan_weight_n=p[P_MPAN] * p[P_G],
        stiffness_n_m=p[P_KPAN],
        damping_n_s_m=p[P_CPAN],
        backlash_m=p[P_GAP],
        static_e0_m=p[P_ES0],
        static_e1_m=p[P_ES1],
    )
    supply = SupplyConstants(
        shared=p[P_QPUMP] > 0.0,
        pump_flow_m3_s=p[P_QPUMP],
        pump_gain_m3_s_pa=p[P_QPUMP] / p[P_PBAND] if p[P_QPUMP] > 0.0 else 0.0,
        setting_pa=p[P_PS],
        gas_volume_m3=p[P_ACCV],
        precharge_pa=p[P_ACCP0],
        inverse_gas_exponent=1.0 / p[P_GASN] if p[P_GASN] > 0.0 else 1.0,
        gas_exponent=p[P_GASN],
        line_compliance_m3_pa=p[P_CLINE],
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
        null_bias=p[P_BIAS],
        null_drift=p[P_DRIFT],
        null_drift_w=p[P_DRIFT_W],
        threshold=p[P_THRESH],
        hysteresis=p[P_HYST],
        delay_fraction=p[P_DFRAC],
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
    return PlantConstants(
        cylinder=cylinder, valve=valve, seals=seals, bike=bike, structure=structure, supply=supply
    )


@njit(cache=True, inline="always")
def _ssqrt(dp: float, v: ValveConstants) -> float:
    """Signed orifice sqrt, linear (same value and slope-limited) for |dp| < linear_dp_pa."""
    if dp >= v.linear_dp_pa:
        return np.sqrt(dp)
    if dp <= -v.linear_dp_pa:
        return -np.sqrt(-dp)
    return dp / v.sqrt_linear_dp


@njit(cache=True, inline="always")
def _valve_flows(xv: float, pa: float, pb: float, ps: float, v: ValveConstants) -> tuple[float, float, float]:
    """Flows into chamber A and out of chamber B, and drawn from the P port [m^3/s], for spool
    opening xv (-1..1) at supply pressure ps [Pa]."""
    pt, cn = v.tank_pa, v.null_leak_m3_s_pa
    opening = v.coefficient * xv
    if xv >= 0.0:
        qa = opening * _ssqrt(ps - pa, v)
        qb = opening * _ssqrt(pb - pt, v)
        qp = qa
    else:
        qa = opening * _ssqrt(pa - pt, v)
        qb = opening * _ssqrt(ps - pb, v)
        qp = -qb
    # laminar null leakage of the lands: P -> port -> T
    qa += cn * (ps - pa) - cn * (pa - pt)
    qb -= cn * (ps - pb) - cn * (pb - pt)
    qp += cn * (ps - pa) + cn * (ps - pb)
    return qa, qb, qp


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
def _bike_rhs(
    y: np.ndarray, pan: tuple[float, float, float, float], b: BikeConstants, dy: np.ndarray
) -> tuple[float, float]:
    """Motorcycle part of dy (deviations from static equilibrium) with the wheel pans at
    pan = (x_0, v_0, x_1, v_1) [m, m/s]; returns the tyre forces front, rear [N]."""
    if not b.enabled:
        for j in range(8):
            dy[Y_BIKE + j] = 0.0
        return 0.0, 0.0
    zs, th, zu0, zu1 = y[Y_ZS], y[Y_TH], y[Y_ZU0], y[Y_ZU1]
    zsd, thd, zu0d, zu1d = y[Y_ZS + 4], y[Y_TH + 4], y[Y_ZU0 + 4], y[Y_ZU1 + 4]
    lf, lr, ct, front, rear = b.cg_to_front_m, b.cg_to_rear_m, b.tyre_damping_n_s_m, b.front, b.rear
    x0 = pan[0] - b.half_stroke_m
    x1 = pan[2] - b.half_stroke_m
    tyre0 = max(0.0, front.static_load_n + front.tyre_n_m * (x0 - zu0) + ct * (pan[1] - zu0d))
    tyre1 = max(0.0, rear.static_load_n + rear.tyre_n_m * (x1 - zu1) + ct * (pan[3] - zu1d))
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
def _joint_force(e: float, ed: float, s: StructureConstants) -> float:
    """Force of the rod-end joint on the wheel pan [N], up positive: a spring-damper in contact, none
    inside the free play 0 <= e <= backlash (e: pan minus rod from the compression-side contact)."""
    if e < 0.0:
        return max(0.0, -s.stiffness_n_m * e - s.damping_n_s_m * ed)  # compression: pushes the pan up
    if e > s.backlash_m:
        return min(0.0, -s.stiffness_n_m * (e - s.backlash_m) - s.damping_n_s_m * ed)
    return 0.0


@njit(cache=True, inline="always")
def _actuator_rhs(
    y: np.ndarray,
    o: int,
    i: int,
    tyre_n: float,
    spool_target: float,
    ps: float,
    c: PlantConstants,
    dy: np.ndarray,
) -> float:
    """Actuator part of dy at state offset o (actuator i); spool_target = u / u_max, the commanded
    opening; ps the supply pressure its valve sees. Returns the flow it draws from the P line [m^3/s]."""
    x, v, pa, pb, xv, w = y[o + Y_X], y[o + Y_V], y[o + Y_PA], y[o + Y_PB], y[o + Y_XV], y[o + Y_WV]
    cyl, valve, seals, st = c.cylinder, c.valve, c.seals, c.structure
    aa, ab, stroke = cyl.area_a_m2, cyl.area_b_m2, cyl.stroke_m
    friction, stop = _friction(v, seals), _end_stop(x, v, stroke, seals)
    force = aa * pa - ab * pb - friction - cyl.moving_weight_n + stop
    if st.enabled:  # the pan on its joint: the tyre loads the pan, the joint the rod
        joint = _joint_force(y[Y_PAN + i], y[Y_PAN + 2 + i], st)
        acc = (force - joint) / cyl.moving_mass_kg
        dy[Y_PAN + i] = y[Y_PAN + 2 + i]
        dy[Y_PAN + 2 + i] = (joint - st.pan_weight_n - tyre_n) / st.pan_mass_kg - acc
    else:
        acc = (force - tyre_n) / cyl.moving_mass_kg
        dy[Y_PAN + i] = 0.0
        dy[Y_PAN + 2 + i] = 0.0
    qa, qb, qp = _valve_flows(xv, pa, pb, ps, valve)
    qi = cyl.cross_leak_m3_s_pa * (pa - pb)
    va = max(cyl.dead_volume_m3 + aa * x, cyl.min_volume_m3)
    vb = max(cyl.dead_volume_m3 + ab * (stroke - x), cyl.min_volume_m3)
    dy[o + Y_X] = v
    dy[o + Y_V] = acc
    # chamber compliance: oil V / beta plus the hose's V_h / beta_h
    dy[o + Y_PA] = (qa - aa * v - qi) / (va * cyl.inverse_bulk_modulus + cyl.hose_compliance_m3_pa)
    dy[o + Y_PB] = (-qb + ab * v + qi) / (vb * cyl.inverse_bulk_modulus + cyl.hose_compliance_m3_pa)
    dy[o + Y_XV] = w
    spool_acc = valve.spool_stiffness * (spool_target - xv) - valve.spool_damping * w
    rate = valve.spool_rate_limit
    if (w >= rate and spool_acc > 0.0) or (w <= -rate and spool_acc < 0.0):
        spool_acc = 0.0
    dy[o + Y_WV] = spool_acc
    return qp


@njit(cache=True, inline="always")
def _supply_rate(ps: float, drawn: float, s: SupplyConstants) -> float:
    """p_s' [Pa/s] of the shared supply: pump flow minus the valves' draw over the accumulator's and
    the P line's compliance (no gas below the pre-charge: the accumulator is empty)."""
    pump = s.pump_gain_m3_s_pa * (s.setting_pa - ps)
    pump = min(max(pump, 0.0), s.pump_flow_m3_s)
    compliance = s.line_compliance_m3_pa
    if ps > s.precharge_pa:
        gas = s.gas_volume_m3 * (s.precharge_pa / ps) ** s.inverse_gas_exponent
        compliance += gas / (s.gas_exponent * ps)
    return (pump - drawn) / compliance


@njit(cache=True, inline="always")
def _rhs(y: np.ndarray, spool_target: tuple[float, float], c: PlantConstants, dy: np.ndarray) -> None:
    """dy = f(y); spool_target = applied valve commands / u_max per actuator (held over a tick)."""
    st = c.structure
    if st.enabled:  # the tyres stand on the pans
        pan = (
            y[Y_X] + y[Y_PAN] - st.static_e0_m,
            y[Y_V] + y[Y_PAN + 2],
            y[6 + Y_X] + y[Y_PAN + 1] - st.static_e1_m,
            y[6 + Y_V] + y[Y_PAN + 3],
        )
    else:
        pan = (y[Y_X], y[Y_V], y[6 + Y_X], y[6 + Y_V])
    tyre0, tyre1 = _bike_rhs(y, pan, c.bike, dy)
    sup = c.supply
    ps = y[Y_SUP] if sup.shared else c.valve.supply_pa
    drawn = _actuator_rhs(y, 0, 0, tyre0, spool_target[0], ps, c, dy)
    drawn += _actuator_rhs(y, 6, 1, tyre1, spool_target[1], ps, c, dy)
    dy[Y_SUP] = _supply_rate(ps, drawn, sup) if sup.shared else 0.0


@njit(cache=True, inline="always")
def _null_drift(t: float, v: ValveConstants) -> float:
    """The slow drift of the valve's null at time t [s], drift sin(2 pi t / period) [1] (0 without drift)."""
    return v.null_drift * np.sin(v.null_drift_w * t) if v.null_drift != 0.0 else 0.0


@njit(cache=True, inline="always")
def _spool_target(opening: float, drift: float, v: ValveConstants) -> float:
    """The spool position the pilot stage drives to for the commanded opening (fraction, after the
    input stage) with the null drift `_null_drift` of this tick: plus the hydraulic null bias and
    that drift; the spool cannot travel beyond full opening (+/-1)."""
    target = opening + v.null_bias
    if v.null_drift != 0.0:
        target += drift
    return min(max(target, -1.0), 1.0)


@njit(cache=True, inline="always")
def _valve_input(u_v: float, io: np.ndarray, i: int, v: ValveConstants) -> float:
    """The valve's input stage for actuator i: command u_v [V] -> commanded opening (fraction).

    Hysteresis: a play (backlash) of width h on the input, so up- and down-going commands give the
    same opening h apart. Threshold: the output moves only once the play's output has moved by the
    threshold since it last did (the pilot's stick-slip). State in io[IO_PLAY], io[IO_STICK].
    """
    r = u_v / v.output_max_v
    play = io[IO_PLAY, i]
    half = 0.5 * v.hysteresis
    if r > play + half:
        play = r - half
    elif r < play - half:
        play = r + half
    io[IO_PLAY, i] = play
    out = io[IO_STICK, i]
    if abs(play - out) >= v.threshold:
        out = play
        io[IO_STICK, i] = out
    return out


@njit(cache=True, inline="always")
def _plant_tick(
    y: np.ndarray,
    applied: np.ndarray,
    t: float,
    io: np.ndarray,
    c: PlantConstants,
    dt: float,
    n_sub: int,
    k: np.ndarray,
    ytmp: np.ndarray,
) -> None:
    """One loop tick of the plant: valve input stage, then RK4 with the fractional I/O delay.

    applied (2,) the commands [V] the delay line hands the valve this tick. With a delay fraction f
    the valve keeps last tick's target for the first f dt of the tick and sees the new one for the
    rest (two spans of at most dt / n_sub per RK4 step: no extra step when f n_sub is whole).
    """
    v = c.valve
    s0 = _valve_input(applied[0], io, 0, v)
    s1 = _valve_input(applied[1], io, 1, v)
    f = v.delay_fraction
    drift = _null_drift(t, v)  # one sine per tick: both valves and both segments see the same t
    # one call site of the (inlined) integrator: segment 0 holds last tick's target for f dt,
    # segment 1 the new one for the rest of the tick
    for segment in range(2):
        if segment == 0:
            if f <= 0.0:
                continue
            a, b, span = io[IO_TARGET, 0], io[IO_TARGET, 1], f * dt
            n = max(1, int(np.ceil(f * n_sub - 1e-9)))
        else:
            a, b, span = s0, s1, (1.0 - f) * dt
            n = n_sub if f <= 0.0 else max(1, int(np.ceil((1.0 - f) * n_sub - 1e-9)))
        _rk4_tick(y, (_spool_target(a, drift, v), _spool_target(b, drift, v)), c, span, n, k, ytmp)
    io[IO_TARGET, 0] = s0
    io[IO_TARGET, 1] = s1


@njit(cache=True, inline="always")
def _push_history(y: np.ndarray, io: np.ndarray) -> None:
    """Shift the position sensor's history and put the pistons' current x, v in front."""
    for i in range(2):
        for j in range(IO_HIST_N - 1, 0, -1):
            io[IO_XHIST + j, i] = io[IO_XHIST + j - 1, i]
            io[IO_VHIST + j, i] = io[IO_VHIST + j - 1, i]
        io[IO_XHIST, i] = y[6 * i + Y_X]
        io[IO_VHIST, i] = y[6 * i + Y_V]


@njit(cache=True, inline="always")
def _latent_position(io: np.ndarray, i: int, latency_ticks: float, dt: float) -> float:
    """Piston position latency_ticks loop ticks before the newest history sample (cubic Hermite
    between the two tick samples around it, from their positions and velocities)."""
    m = int(latency_ticks)
    r = latency_ticks - m
    if m > IO_HIST_N - 2:
        m, r = IO_HIST_N - 2, 1.0
    x1, v1 = io[IO_XHIST + m, i], io[IO_VHIST + m, i]  # the newer sample
    x0, v0 = io[IO_XHIST + m + 1, i], io[IO_VHIST + m + 1, i]  # one tick older
    s = 1.0 - r  # where the reading lies between them (0 = older, 1 = newer)
    s2 = s * s
    s3 = s2 * s
    return (
        (2.0 * s3 - 3.0 * s2 + 1.0) * x0
        + (s3 - 2.0 * s2 + s) * dt * v0
        + (-2.0 * s3 + 3.0 * s2) * x1
        + (s3 - s2) * dt * v1
    )


@njit(cache=True, inline="always")
def _rk4_tick(
    y: np.ndarray,
    target: tuple[float, float],
    c: PlantConstants,
    dt: float,
    n_sub: int,
    k: np.ndarray,
    ytmp: np.ndarray,
) -> None:
    """Advance y in place by dt with n_sub RK4 sub-steps; target: spool targets (`_spool_target`), held.

    k (4, Y_SIZE) and ytmp (Y_SIZE,) are scratch (stage derivatives, stage state).
    """
    h = dt / n_sub
    half_h = 0.5 * h
    sixth_h = h / 6.0
    rate = c.valve.spool_rate_limit
    k1, k2, k3, k4 = k[0], k[1], k[2], k[3]
    for _ in range(n_sub):
        # the four stages share one (inlined) copy of the RHS: a quarter of the compiled code (compile
        # time) for the same operations; stage s evaluates at y + w_s k_(s-1), w = 0, h/2, h/2, h
        for j in range(Y_SIZE):
            ytmp[j] = y[j]
        for stage in range(4):
            ks = k[stage]
            _rhs(ytmp, target, c, ks)
            if stage < 3:
                w = h if stage == 2 else half_h
                for j in range(Y_SIZE):
                    ytmp[j] = y[j] + w * ks[j]
        for j in range(Y_SIZE):
            y[j] += sixth_h * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        for o in (0, 6):
            y[o + Y_PA] = max(y[o + Y_PA], 0.0)
            y[o + Y_PB] = max(y[o + Y_PB], 0.0)
            y[o + Y_WV] = min(max(y[o + Y_WV], -rate), rate)
        y[Y_SUP] = max(y[Y_SUP], 0.0)


@njit(cache=True)
def _rhs_from_vector(y: np.ndarray, u_v: np.ndarray, p: np.ndarray, t: float, dy: np.ndarray) -> None:
    """`_rhs` for valve commands u_v (2,) [V] at time t [s] and the parameter vector p (P_SIZE,)."""
    c = plant_constants(p)
    umax, drift = c.valve.output_max_v, _null_drift(t, c.valve)
    _rhs(
        y, (_spool_target(u_v[0] / umax, drift, c.valve), _spool_target(u_v[1] / umax, drift, c.valve)), c, dy
    )


@njit(cache=True)
def _integrate_ticks(
    y: np.ndarray,
    u_v: np.ndarray,
    p: np.ndarray,
    dt: float,
    n_sub: int,
    t0: float,
    io: np.ndarray,
    out: np.ndarray,
) -> None:
    """Compiled loop of `integrate_ticks`: out (N + 1, Y_SIZE) = y and the states after each tick
    (the valve's input stage and fractional delay as in the closed loop, from the I/O state io)."""
    c = plant_constants(p)
    k = np.zeros((4, Y_SIZE))
    ytmp = np.zeros(Y_SIZE)
    out[0] = y
    for n in range(u_v.shape[0]):
        _plant_tick(y, u_v[n], t0 + n * dt, io, c, dt, n_sub, k, ytmp)
        out[n + 1] = y


def rhs(y: np.ndarray, u_v: np.ndarray, params: PlantParams | np.ndarray, t_s: float = 0.0) -> np.ndarray:
    """dy/dt (Y_SIZE,) at state y (Y_SIZE,) with valve commands u_v (2,) [V] held since the tick at t_s
    (the null-bias drift is evaluated there, as the loop does; the input stage's threshold and
    hysteresis are not applied: u_v is the opening commanded; for solve_ivp and tests)."""
    p = params.to_array() if isinstance(params, PlantParams) else np.asarray(params, dtype=float)
    dy = np.zeros(Y_SIZE)
    _rhs_from_vector(np.asarray(y, dtype=float), np.asarray(u_v, dtype=float), p, float(t_s), dy)
    return dy


def integrate_ticks(
    y0: np.ndarray,
    u_v: np.ndarray,
    params: PlantParams,
    dt_s: float,
    n_sub: int,
    t0_s: float = 0.0,
    io0: np.ndarray | None = None,
) -> np.ndarray:
    """Open-loop: states after each tick, (N+1, Y_SIZE), for commands u_v (N, 2) [V] held per tick.

    t0_s: time of the first tick [s] (the null bias drifts with it); io0 (IO_ROWS, 2): the plant-side
    I/O state to start from (the valve's input stage; default: at null), e.g. a closed loop's at
    the tick the replay starts, so the replay reproduces it."""
    if n_sub < 1:
        raise ValueError("n_sub must be >= 1")
    u = np.ascontiguousarray(u_v, dtype=float)
    out = np.empty((u.shape[0] + 1, Y_SIZE))
    io = np.zeros((IO_ROWS, 2)) if io0 is None else np.array(io0, dtype=float)
    _integrate_ticks(np.array(y0, dtype=float), u, params.to_array(), dt_s, n_sub, float(t0_s), io, out)
    return out


def equilibrium_state(params: PlantParams, x0_m: tuple[float, float] | None = None) -> np.ndarray:
    """Static state: pistons at x0_m (default mid-stroke), at rest, carrying piston + bike weight.

    Chamber pressures balance the load with p_A + p_B = P_s + P_t (valve at null); the bike sits at
    its static equilibrium (all deviations 0). Returns (Y_SIZE,).
    """
    y = np.zeros(Y_SIZE)
    loads = params.static_tyre_loads_n()
    stroke = params.stroke_m
    bias = params.valve_null_bias if params.imperfections else 0.0
    arr = params.to_array()
    ps = params.static_supply_pressure_pa()
    y[Y_SUP] = ps
    for i in range(2):
        o = 6 * i
        x = stroke / 2 if x0_m is None else x0_m[i]
        load = params.moving_mass_kg * 9.81 + loads[i]
        y[Y_PAN + i] = arr[P_ES0 + i]  # the joint compressed by the pan and its wheel (0 if rigid)
        # A_A p_A - A_B p_B = load and p_A + p_B = P_s + P_t
        psum = ps + params.tank_pressure_pa
        pa = (load + params.area_b_m2 * psum) / (params.chamber_area_a_m2 + params.area_b_m2)
        y[o + Y_X] = x
        y[o + Y_XV] = bias  # the spool rests at its null bias for zero command
        y[o + Y_PA] = pa
        y[o + Y_PB] = psum - pa
    if x0_m is not None and params.with_bike:
        # bike deviations follow the pistons so that the tyres keep their static load
        d = np.asarray(x0_m) - stroke / 2
        y[Y_ZU0], y[Y_ZU1] = d[0], d[1]
        lf, lr = arr[P_LF], arr[P_LR]
        th = (d[0] - d[1]) / (lf + lr)
        y[Y_TH] = th
        y[Y_ZS] = d[0] - lf * th
    return y
