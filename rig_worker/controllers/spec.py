"""Controller choices as frozen dataclasses (gains with units) and their packing into the compiled arrays.

`ControllerSpec.build(datasheet, dt_s)` turns a choice into (kind, params (2, CP_SIZE), state
(2, CS_SIZE)) for `controller_step`. Model-based controllers are given the design model, a
`RigDatasheet` (what the lab knows: Table 2 values, catalogues, drawings, or a stored
identification), never the simulated "true" rig: this package does not import rig_worker.plant.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rig_worker.controllers import layout as L
from rig_worker.controllers.datasheet import RigDatasheet
from rig_worker.controllers.identifier import MAX_DELAY as MAX_IDENTIFIER_DELAY
from rig_worker.controllers.identifier import pack_identifier

THETA_NAMES = ("f1", "f2", "f3")


@dataclass(frozen=True)
class PidGains:
    """PID + velocity / acceleration feed-forward + delta-P feedback gains (per actuator, same for both)."""

    kp_v_m: float = 2000.0  # [V/m]
    ki_v_m_s: float = 0.0  # [V/(m s)]
    kd_v_s_m: float = 0.0  # [V s/m]
    kff_v_s_m: float = 15.7  # [V s/m]; nominal inverse flow gain A 10 sqrt(2) / (K_v sqrt(P_s - P_L0))
    derivative_cutoff_hz: float = 100.0  # [Hz]
    reference_lead_s: float = 0.0  # preview of the reference [s] (0: the classic baseline)
    kaff_v_s2_m: float = 0.0  # acceleration feed-forward [V s^2/m]
    kdp_v_pa: float = 0.0  # delta-P (dynamic load pressure) feedback [V/Pa]
    dp_highpass_hz: float = 1.0  # corner of the delta-P high-pass [Hz]


@dataclass(frozen=True)
class BacksteppingGains:
    """Backstepping law gains and options (adaptive when any gamma is > 0)."""

    k1_per_s: float = 150.0
    k2_per_s: float = 150.0
    k3_per_s: float = 150.0
    gamma: tuple[float, float, float] = (0.0, 0.0, 0.0)  # normalised adaptation gains [1]
    theta_lo: tuple[float, float, float] = (0.3, 0.0, 0.3)  # projection bounds of estimate / nominal
    theta_hi: tuple[float, float, float] = (3.0, 20.0, 3.0)
    observer: str = "eso"  # "eso": extended-state observer (velocity + load); "diff": differentiator
    observer_hz: float = 40.0  # observer / differentiator bandwidth [Hz]
    load_compensation: bool = True  # use the observed load force in phi2 (observer "eso" only)
    valve_tau_s: float = 0.0  # first-order valve lag compensated (0: off) [s]
    command_filter_hz: float = 60.0  # bandwidth of the command filter differentiating u_d [Hz]
    deadzone_pa: float = 0.0  # |z2| below this does not adapt [Pa]
    adapt_min_velocity_m_s: float = 5e-3  # Eq. 16 adapts only while the reference's rms velocity exceeds this
    mass_factor: float = 1.0  # M used = factor x (piston + platform + unsprung mass)
    desired_compensation: bool = True  # f1 term and its regressor use x_r' (the paper: the estimated x2)
    reference_lead_s: float = 0.0  # preview of the reference [s], cancels the valve + I/O lag (0: off)
    # estimates / nominal at the start (a warm start, e.g. from the last run on this rig); with a
    # monitoring identifier they start the identifier, the law's own Eq. 16 values start at 1
    theta_initial: tuple[float, float, float] = (1.0, 1.0, 1.0)
    identifier: bool = False  # on-line RLS identifier of f1, f2, f3 on the filtered pressure equation
    identifier_feeds_law: bool = False  # True: the law uses its estimates; False: it only monitors
    identifier_hz: float = 40.0  # bandwidth of the identifier's regression filter H(s) [Hz]
    identifier_memory_s: float = 30.0  # RLS forgetting time constant [s] (oil warms over minutes)
    identifier_warmup_s: float = 0.2  # filter settling before the identifier updates [s]
    identifier_min_velocity_m_s: float = 5e-3  # no update below this filtered piston speed [m/s]
    # the identifier's valve model (None: the nominal plant's datasheet value), e.g. identified from a
    # previous run by hydraulic_id.identify_hydraulics (HydraulicIdentification.valve_model())
    valve_model_freq_hz: float | None = None  # spool natural frequency [Hz]
    valve_model_zeta: float | None = None  # spool damping ratio [1]
    valve_model_delay_ticks: int | None = None  # I/O delay [loop ticks]
    # valve-offset (null bias) adaptation: u = u_law - b^, b^' = -gamma_b f3 s z2 / P_s^2 - sigma b^
    bias_gamma: float = 0.0  # [V^2]; 0: off
    bias_sigma_per_s: float = 0.01  # leakage of b^ [1/s] (sigma modification: forgets in ~100 s)
    bias_max_v: float = 2.0  # projection |b^| <= this [V] (20 % of the command range)
    # integral action in the first backstepping step: z1 = x_r' + k1 e + k_i int(e) - x2 (0: off)
    integral_per_s2: float = 0.0  # k_i [1/s^2]
    # feedback filter on the measured load pressure the law feeds back (against a structural mode):
    # "lowpass" (2nd order, Q = pressure_filter_q, 0.707: Butterworth) or "notch" at pressure_filter_hz
    pressure_filter_hz: float = 0.0  # [Hz]; 0: off
    pressure_filter: str = "lowpass"
    pressure_filter_q: float = 0.707  # [1]
    # robust adaptation of Eq. 16: leakage towards the design model and a rate bound
    theta_sigma_per_s: float = 0.0  # theta' = ... - sigma (theta - 1) [1/s]; 0: off
    theta_rate_max_per_s: float = 0.0  # |theta'| <= this [1/s]; 0: unbounded

    def __post_init__(self) -> None:
        if self.observer not in ("eso", "diff"):
            raise ValueError("observer must be 'eso' or 'diff'")
        if self.pressure_filter not in ("lowpass", "notch"):
            raise ValueError("pressure_filter must be 'lowpass' or 'notch'")
        for name in ("pressure_filter_hz", "theta_sigma_per_s", "theta_rate_max_per_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be >= 0, got {value}")
        if not (np.isfinite(self.pressure_filter_q) and self.pressure_filter_q > 0):
            raise ValueError(f"pressure_filter_q must be positive, got {self.pressure_filter_q}")
        for lo, hi in zip(self.theta_lo, self.theta_hi, strict=True):
            if not lo <= 1.0 <= hi:
                raise ValueError("projection bounds must contain the nominal value 1")
        for lo, t0, hi in zip(self.theta_lo, self.theta_initial, self.theta_hi, strict=True):
            if not lo <= t0 <= hi:
                raise ValueError("initial estimates must lie inside the projection bounds")
        if self.theta_lo[2] <= 0.0:
            raise ValueError("theta_3 lower bound must be > 0 (f3 estimate away from zero)")
        for name in ("valve_model_freq_hz", "valve_model_zeta"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive, got {value}")
        delay = self.valve_model_delay_ticks
        if delay is not None and (delay != int(delay) or not 0 <= delay <= MAX_IDENTIFIER_DELAY):
            raise ValueError(
                f"valve_model_delay_ticks must be an integer in 0..{MAX_IDENTIFIER_DELAY}, got {delay}"
            )


@dataclass(frozen=True)
class ControllerSpec:
    """A named controller: kind "pid" or "backstepping" (adaptive or fixed) and its gains."""

    name: str
    kind: str
    pid: PidGains = field(default_factory=PidGains)
    backstepping: BacksteppingGains = field(default_factory=BacksteppingGains)

    @property
    def adaptive(self) -> bool:
        g = self.backstepping
        return self.kind == "backstepping" and (g.identifier or any(v > 0 for v in g.gamma))

    @property
    def theta_names(self) -> tuple[str, ...]:
        return THETA_NAMES if self.kind == "backstepping" else ()

    def with_gains(self, **changes: Any) -> ControllerSpec:
        """A copy with some gains replaced (keys of PidGains or BacksteppingGains)."""
        if self.kind == "pid":
            return replace(self, pid=replace(self.pid, **changes))
        return replace(self, backstepping=replace(self.backstepping, **changes))

    def to_dict(self) -> dict[str, Any]:
        gains = asdict(self.pid if self.kind == "pid" else self.backstepping)
        return {"name": self.name, "kind": self.kind, "gains": gains}

    def build(
        self, datasheet: RigDatasheet, dt_s: float
    ) -> tuple[int, NDArray[np.float64], NDArray[np.float64]]:
        """(kind, params (2, CP_SIZE), state (2, CS_SIZE)) for `controller_step`, from the design model."""
        if not isinstance(datasheet, RigDatasheet):
            raise TypeError(
                f"controllers are built from a RigDatasheet (the design model), got {type(datasheet).__name__}"
            )
        if not dt_s > 0:
            raise ValueError("dt_s must be positive")
        nominal = datasheet
        params = np.zeros((2, L.CP_SIZE))
        state = np.zeros((2, L.CS_SIZE))
        params[:, L.CP_DT] = dt_s
        params[:, L.CP_UMAX] = nominal.output_max_v
        if self.kind == "pid":
            pg = self.pid
            params[:, L.PID_KP] = pg.kp_v_m
            params[:, L.PID_KI] = pg.ki_v_m_s
            params[:, L.PID_KD] = pg.kd_v_s_m
            params[:, L.PID_KFF] = pg.kff_v_s_m
            params[:, L.PID_WD] = 2 * np.pi * pg.derivative_cutoff_hz
            params[:, L.PID_ALPHA] = 1.0 - np.exp(-2 * np.pi * pg.derivative_cutoff_hz * dt_s)
            params[:, L.CP_LEAD] = pg.reference_lead_s
            params[:, L.PID_KAFF] = pg.kaff_v_s2_m
            params[:, L.PID_KDP] = pg.kdp_v_pa
            params[:, L.PID_WDP] = 2 * np.pi * pg.dp_highpass_hz
            params[:, L.PID_ALPHA_AREA] = nominal.area_b_m2 / nominal.area_a_m2
            return L.KIND_PID, params, state
        if self.kind != "backstepping":
            raise ValueError(f"unknown controller kind {self.kind!r}")
        g = self.backstepping
        f1, f2, f3 = nominal.hydraulic_coefficients()
        unsprung = (nominal.unsprung_front_kg, nominal.unsprung_rear_kg) if nominal.with_bike else (0.0, 0.0)
        for i in range(2):
            p = params[i]
            p[L.BS_K1], p[L.BS_K2], p[L.BS_K3] = g.k1_per_s, g.k2_per_s, g.k3_per_s
            p[L.BS_G1 : L.BS_G1 + 3] = g.gamma
            p[L.BS_F1N], p[L.BS_F2N], p[L.BS_F3N] = f1, f2, f3
            p[L.BS_AREA] = nominal.area_a_m2
            p[L.BS_MASS] = g.mass_factor * (nominal.moving_mass_kg + unsprung[i])
            p[L.BS_PS] = nominal.supply_pressure_pa
            p[L.BS_F0] = np.nan  # static load from the first pressure reading
            p[L.BS_LO : L.BS_LO + 3] = g.theta_lo
            p[L.BS_HI : L.BS_HI + 3] = g.theta_hi
            p[L.BS_WOBS] = 2 * np.pi * g.observer_hz
            p[L.BS_OBS] = 1.0 if g.observer == "eso" else 0.0
            p[L.BS_DIST] = 1.0 if g.load_compensation else 0.0
            p[L.BS_TAUV] = g.valve_tau_s
            p[L.BS_WCF] = 2 * np.pi * g.command_filter_hz
            p[L.BS_DEADZONE] = g.deadzone_pa
            p[L.BS_ADAPT_VMIN] = g.adapt_min_velocity_m_s
            p[L.BS_DESIRED] = 1.0 if g.desired_compensation else 0.0
            p[L.CP_LEAD] = g.reference_lead_s
            p[L.BS_ALPHA] = nominal.area_b_m2 / nominal.area_a_m2
            p[L.BS_KSA], p[L.BS_KSB] = nominal.valve_weights()
            p[L.BS_PT] = nominal.tank_pressure_pa
            p[L.BS_KI] = g.integral_per_s2
            p[L.BS_GB] = g.bias_gamma
            p[L.BS_SIGMA] = g.bias_sigma_per_s
            p[L.BS_BMAX] = g.bias_max_v
            p[L.BS_PF_B0 : L.BS_PF_B0 + 5] = feedback_biquad(
                g.pressure_filter, g.pressure_filter_hz, g.pressure_filter_q, dt_s
            )
            p[L.BS_THSIGMA] = g.theta_sigma_per_s
            p[L.BS_THRATE] = g.theta_rate_max_per_s
            state[i, L.CS_THETA : L.CS_THETA + 3] = g.theta_initial
            if g.identifier:
                pack_identifier(
                    p,
                    dt_s=dt_s,
                    bandwidth_hz=g.identifier_hz,
                    memory_s=g.identifier_memory_s,
                    warmup_s=g.identifier_warmup_s,
                    min_velocity_m_s=g.identifier_min_velocity_m_s,
                    valve_freq_hz=_or_nominal(g.valve_model_freq_hz, nominal.valve_freq_hz),
                    valve_zeta=_or_nominal(g.valve_model_zeta, nominal.valve_zeta),
                    io_delay_ticks=int(_or_nominal(g.valve_model_delay_ticks, nominal.io_delay_ticks)),
                    pressure_tau_s=nominal.pressure_tau_s,
                )
                p[L.ID_FEED] = 1.0 if g.identifier_feeds_law else 0.0
        return L.KIND_BACKSTEPPING, params, state


def feedback_biquad(kind: str, freq_hz: float, q: float, dt_s: float) -> NDArray[np.float64]:
    """(5,) b0, b1, b2, a1, a2 (a0 = 1) of a unity-DC-gain low-pass or notch at freq_hz (bilinear, pre-warped;
    RBJ cookbook); all zeros (off) when freq_hz is 0 or at or above the Nyquist frequency."""
    if freq_hz <= 0.0 or freq_hz >= 0.5 / dt_s:
        return np.zeros(5)
    w0 = 2.0 * np.pi * freq_hz * dt_s
    alpha = np.sin(w0) / (2.0 * q)
    c = np.cos(w0)
    if kind == "lowpass":
        b = np.array([(1.0 - c) / 2.0, 1.0 - c, (1.0 - c) / 2.0])
    else:
        b = np.array([1.0, -2.0 * c, 1.0])
    a0 = 1.0 + alpha
    return np.concatenate([b / a0, np.array([-2.0 * c, 1.0 - alpha]) / a0])


def valve_model_gains(freq_hz: float, zeta: float, delay_ticks: int) -> dict[str, Any]:
    """BacksteppingGains values that give the on-line identifier this valve model."""
    return {"valve_model_freq_hz": freq_hz, "valve_model_zeta": zeta, "valve_model_delay_ticks": delay_ticks}


def datasheet_valve_model(designed: RigDatasheet) -> dict[str, Any]:
    """The identifier's valve model of the rig as designed."""
    return valve_model_gains(designed.valve_freq_hz, designed.valve_zeta, designed.io_delay_ticks)


def _or_nominal(value: float | None, nominal: float) -> float:
    return nominal if value is None else value


def spec_from_dict(data: dict[str, Any]) -> ControllerSpec:
    """Inverse of `ControllerSpec.to_dict` (for run payloads); raises ValueError on unknown fields."""
    kind = data.get("kind")
    gains = dict(data.get("gains") or {})
    if kind not in ("pid", "backstepping"):
        raise ValueError(f"unknown controller kind {kind!r}")
    known = {f.name for f in fields(PidGains if kind == "pid" else BacksteppingGains)}
    unknown = set(gains) - known
    if unknown:
        raise ValueError(f"unknown gains for {kind}: {sorted(unknown)}")
    for key in ("gamma", "theta_lo", "theta_hi", "theta_initial"):
        if key in gains:
            gains[key] = tuple(float(v) for v in gains[key])
    name = str(data.get("name", kind))
    if kind == "pid":
        return ControllerSpec(name=name, kind="pid", pid=PidGains(**gains))
    return ControllerSpec(name=name, kind="backstepping", backstepping=BacksteppingGains(**gains))
