"""Named controller presets: the tuned defaults (with how they were obtained) and the paper's gains.

Tuning method (the same for every tuned preset: `benchmarks/tune_controllers.py`): a bounded
Nelder-Mead search over the log of the listed gains, started from the previous preset (backstepping:
from a hand-found stable point, adaptive: from the tuned backstepping gains), the same budget of
objective evaluations per controller (TUNING_BUDGET), on the Monte-Carlo protocol of issue 10: 50
random training rigs drawn from the documented ranges (benchmarks/mc_rigs.py), 30 s (pid, pid-dp,
backstepping; 15 s for adaptive) on one of 4 training roads each, stress rigs that must complete first
(valve gain x1.5, one extra tick of delay, wheel-pan mode 60, 30 and 100 Hz; and the slow corner of
the documented ranges on soft and stiff hydraulics, mc_rigs.corner_rigs), then the response
requirement (closed-loop |x / x_ref| <= +3 dB over 0.5-40 Hz on the nominal rig; pid, pid-dp,
backstepping: adaptive met it untuned, 1.03), objective (mean + worst) / 2 of relative RMSE plus a
u_rms penalty (10+ for a trip).
Held-out rigs and roads and the ../shared/data files are never used. Values are the optimiser's
output rounded to 3 significant digits (TUNED_ON records the run).

Presets:
  adaptive           the paper's law (Eq. 8-16, derivation in ../shared/paper/NOTES.md) with normalised estimates,
                     projection, exact sign(u), x2 from a differentiating filter, a tuned
                     valve-lag lead and effective mass, and beside it the on-line identifier of
                     the physical f1, f2, f3 (its estimates are the ones recorded)
  adaptive-identified  the same law fed by the identifier's estimates, Eq. 16 adapting
                     corrections of them (tuned separately; tracks worse, see docs/simulation.md)
  backstepping       the same law with adaptation of f1..f3 off, with integral action, the
                     valve-offset adaptation and a 16.2 Hz low-pass on the load pressure it feeds
                     back (the wheel-pan mode); the DEFAULT of `roadlab simulate` and the server
                     by the issue's rule: since the re-tune with the response requirement the best
                     median RMSE on the fresh held-out rigs 40-59 (0.203 mm, pid-dp 0.229), no
                     limit cycle or trip on any held-out case (docs/simulation.md)
  adaptive-extended  + extended-state observer (velocity and load force), load compensation,
                     desired-trajectory flow compensation and valve-lag compensation
  pid                PID with velocity feed-forward, the plain baseline (the default until the
                     model-based laws were made robust: gain margin x1.48 on the default rig)
  pid-dp             PID with velocity and acceleration feed-forward and delta-P (dynamic load
                     pressure) feedback: the structure a lab's commercial servo controller offers
  paper-gains        Table 2's gains taken as SI at 1 kHz (diverges: see docs/simulation.md)
"""

from __future__ import annotations

from dataclasses import replace

from rig_worker.controllers.spec import BacksteppingGains, ControllerSpec, PidGains

TUNING_BUDGET = 60  # objective evaluations per controller, each 50 random rigs x 30 s + the stress rigs
TUNED_ON = (
    "benchmarks/tune_controllers.py --budget 60 --rigs 50 --duration 15 (local search; credible default rig "
    "with the wheel-pan mode, 2026-12-17); objectives start -> tuned: backstepping 0.131 -> 0.0824, "
    "adaptive 6.38 -> 0.151, pid 0.115 -> 0.105, pid-dp 0.108 -> 0.0836 (adaptive-identified, "
    "adaptive-extended and paper-gains not re-tuned: tuned on the double-rod rig); 2026-12-18 with the "
    "slow-corner stress rigs and --duration 30: backstepping 0.1008 -> 0.0881 (from k2 55), pid-dp 0.0862 -> "
    "0.0645 (from Kp 2800, corners on the road only); 2026-12-18 with the response requirement too, "
    "--duration 30, from the previous presets (all three failed it): pid-dp 12.38 -> 0.1004, "
    "backstepping 12.42 -> 0.0974, pid 23.40 (failed the slow corners) -> 0.1215; adaptive not re-tuned"
)
# the rule: the preset that wins on held-out rigs among those with no limit cycle or trip there that
# meet the stability requirement (fresh rigs 40-59, 2026-12-18: docs/simulation.md)
DEFAULT = "backstepping"

PID = ControllerSpec(
    name="pid",
    kind="pid",
    pid=PidGains(
        kp_v_m=1000.0,
        ki_v_m_s=1070.0,
        kd_v_s_m=15.2,
        kff_v_s_m=22.1,
        derivative_cutoff_hz=400.0,  # on its upper search bound (0.8 x Nyquist): in effect unfiltered
    ),
)

PID_DP = ControllerSpec(
    name="pid-dp",
    kind="pid",
    pid=PidGains(
        kp_v_m=1700.0,
        ki_v_m_s=1150.0,
        kd_v_s_m=9.05,
        kff_v_s_m=18.6,
        derivative_cutoff_hz=263.0,
        kaff_v_s2_m=0.0736,  # inside its search bound (+/-0.4 now; it ended on 0.05 and on 0.1 before)
        kdp_v_pa=8.30e-08,
        dp_highpass_hz=3.72,
    ),
)

# the paper's structure: differentiator velocity, estimated x2 in the flow term, no extras
_PAPER_STRUCTURE = BacksteppingGains(
    observer="diff", load_compensation=False, desired_compensation=False, command_filter_hz=60.0
)

BACKSTEPPING = ControllerSpec(
    name="backstepping",
    kind="backstepping",
    backstepping=replace(
        _PAPER_STRUCTURE,
        k1_per_s=581.0,
        k2_per_s=68.9,
        k3_per_s=1100.0,
        observer_hz=24.1,
        mass_factor=4.91,
        valve_tau_s=0.00392,
        command_filter_hz=80.7,
        bias_gamma=0.336,
        integral_per_s2=551.0,  # ~ 1 s integral time (set, not tuned)
        pressure_filter_hz=16.2,  # low-pass on the fed-back load pressure: the wheel-pan mode's filter
    ),
)

# the default: the paper's law adapting by Eq. 16 (tuned), with the on-line identifier beside it
# estimating the physical f1, f2, f3 (it does not feed the law: see docs/simulation.md)
ADAPTIVE = ControllerSpec(
    name="adaptive",
    kind="backstepping",
    backstepping=replace(
        _PAPER_STRUCTURE,
        k1_per_s=419.0,
        k2_per_s=97.5,
        k3_per_s=1360.0,
        observer_hz=23.3,
        mass_factor=3.94,
        valve_tau_s=0.00358,
        command_filter_hz=76.0,
        gamma=(0.00014, 0.0, 0.0193),
        identifier=True,
        bias_gamma=0.451,
        integral_per_s2=548.0,  # k1 / k_i = 0.76 s integral time (set, not tuned)
        pressure_filter_hz=18.6,
        # robust adaptation: f3^ never below 0.62 x the datasheet's (a low estimate is a high loop
        # gain), sigma leakage towards the datasheet, a dead zone of 0.5 bar on z2, |theta'| <= 0.5 1/s
        theta_lo=(0.3, 0.0, 0.619),
        theta_sigma_per_s=0.0653,
        deadzone_pa=5.0e4,
        theta_rate_max_per_s=0.5,
    ),
)

# the law fed by the identifier's physical estimates, Eq. 16 adapting corrections of them
ADAPTIVE_IDENTIFIED = ControllerSpec(
    name="adaptive-identified",
    kind="backstepping",
    backstepping=replace(
        _PAPER_STRUCTURE,
        k1_per_s=326.0,
        k2_per_s=554.0,
        k3_per_s=495.0,
        observer_hz=146.0,
        mass_factor=3.78,
        valve_tau_s=3.88e-3,
        gamma=(0.000246, 0.0, 0.000594),
        identifier=True,
        identifier_feeds_law=True,
    ),
)

ADAPTIVE_EXTENDED = ControllerSpec(
    name="adaptive-extended",
    kind="backstepping",
    backstepping=BacksteppingGains(
        k1_per_s=363.0,
        k2_per_s=187.0,
        k3_per_s=245.0,
        gamma=(2.70, 0.0, 0.000960),
        observer="eso",
        observer_hz=110.0,
        mass_factor=3.15,
        load_compensation=True,
        valve_tau_s=4.57e-3,
        command_filter_hz=39.8,
        desired_compensation=True,
    ),
)

# Table 2's gains taken as SI at 1 kHz (k = 9800, 5000, 3600 1/s; Gamma = 700 in the units of
# f_i, i.e. gamma_i = 700 P_s^2 / f_i,nom^2): error dynamics beyond the Nyquist rate (../shared/paper/NOTES.md).
PAPER_GAINS = ControllerSpec(
    name="paper-gains",
    kind="backstepping",
    backstepping=replace(
        _PAPER_STRUCTURE,
        k1_per_s=9800.0,
        k2_per_s=5000.0,
        k3_per_s=3600.0,
        gamma=(
            700.0 * (210e5 / 2.7586e10) ** 2,
            700.0 * (210e5 / 25.618) ** 2,
            700.0 * (210e5 / 4.0665e5) ** 2,
        ),
        theta_hi=(3.0, 1e12, 3.0),
        observer_hz=200.0,
        valve_tau_s=0.0,
    ),
)

PRESETS: dict[str, ControllerSpec] = {
    s.name: s
    for s in (
        ADAPTIVE,
        ADAPTIVE_IDENTIFIED,
        BACKSTEPPING,
        PID,
        PID_DP,
        ADAPTIVE_EXTENDED,
        PAPER_GAINS,
    )
}


def preset(name: str) -> ControllerSpec:
    """The named preset; ValueError listing the names otherwise."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(PRESETS)}") from None
