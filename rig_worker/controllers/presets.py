"""Named controller presets: the tuned defaults (with how they were obtained) and the paper's gains.

Tuning method (the same for every tuned preset: `benchmarks/tune_controllers.py`): scipy
`differential_evolution` over the log of the listed gains, the same budget of closed-loop
evaluations per controller (TUNING_BUDGET), minimising the mean relative RMSE over the same
training references (ISO 8608 class B at 50 km/h seed 101 and class D at 30 km/h seed 202,
10 s each) on two training rigs (nominal; bulk modulus x0.8 with valve gain x0.85), default
imperfections and the bike. Never the benchmark's references or its mismatch. Values are the
optimiser's output rounded to 3 significant digits (TUNED_ON records the run).

Presets:
  adaptive           the paper's law (Eq. 8-16, NOTES.md derivation) with normalised estimates,
                     projection, exact sign(u), x2 from a differentiating filter: the default
  backstepping       the same law with adaptation off (ablation)
  adaptive-extended  + extended-state observer (velocity and load force), load compensation,
                     desired-trajectory flow compensation and valve-lag compensation
  pid                PID with velocity feed-forward, the industry baseline
  paper-gains        Table 2's gains taken as SI at 1 kHz (diverges: see docs/simulation.md)
"""

from __future__ import annotations

from rig_worker.controllers.spec import BacksteppingGains, ControllerSpec, PidGains

TUNING_BUDGET = 600  # closed-loop evaluations per controller, each over 2 references x 2 rigs
TUNED_ON = "benchmarks/tune_controllers.py --budget 600, mass_factor in [0.3, 4] (objectives in docs/simulation.md)"

PID = ControllerSpec(
    name="pid",
    kind="pid",
    pid=PidGains(kp_v_m=5740.0, ki_v_m_s=488.0, kd_v_s_m=9.73, kff_v_s_m=14.7, derivative_cutoff_hz=357.0),
)

# the paper's structure: differentiator velocity, estimated x2 in the flow term, no extras
_PAPER_STRUCTURE = dict(
    observer="diff", load_compensation=False, desired_compensation=False, command_filter_hz=60.0
)

BACKSTEPPING = ControllerSpec(
    name="backstepping",
    kind="backstepping",
    backstepping=BacksteppingGains(
        k1_per_s=689.0,
        k2_per_s=878.0,
        k3_per_s=743.0,
        observer_hz=18.5,
        mass_factor=2.13,
        valve_tau_s=1.10e-3,
        **_PAPER_STRUCTURE,
    ),
)

ADAPTIVE = ControllerSpec(
    name="adaptive",
    kind="backstepping",
    backstepping=BacksteppingGains(
        k1_per_s=485.0,
        k2_per_s=519.0,
        k3_per_s=636.0,
        observer_hz=111.0,
        mass_factor=3.66,
        valve_tau_s=1.89e-3,
        gamma=(0.00871, 0.0, 0.386),
        **_PAPER_STRUCTURE,
    ),
)

ADAPTIVE_EXTENDED = ControllerSpec(
    name="adaptive-extended",
    kind="backstepping",
    backstepping=BacksteppingGains(
        k1_per_s=485.0,
        k2_per_s=221.0,
        k3_per_s=404.0,
        gamma=(1.31, 0.0, 0.00102),
        observer="eso",
        observer_hz=101.0,
        mass_factor=1.80,
        load_compensation=True,
        valve_tau_s=4.76e-3,
        command_filter_hz=125.0,
        desired_compensation=True,
    ),
)

# Table 2's gains taken as SI at 1 kHz (k = 9800, 5000, 3600 1/s; Gamma = 700 in the units of
# f_i, i.e. gamma_i = 700 P_s^2 / f_i,nom^2): error dynamics beyond the Nyquist rate (NOTES.md).
PAPER_GAINS = ControllerSpec(
    name="paper-gains",
    kind="backstepping",
    backstepping=BacksteppingGains(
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
        **_PAPER_STRUCTURE,
    ),
)

PRESETS: dict[str, ControllerSpec] = {
    s.name: s for s in (ADAPTIVE, BACKSTEPPING, PID, ADAPTIVE_EXTENDED, PAPER_GAINS)
}


def preset(name: str) -> ControllerSpec:
    """The named preset; ValueError listing the names otherwise."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(PRESETS)}") from None
