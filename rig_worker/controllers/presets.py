"""Named controller presets: the tuned defaults (with how they were obtained) and the paper's gains.

Tuning method (the same for every tuned preset, `benchmarks/tune_controllers.py`): scipy
`differential_evolution` over the log of the listed gains, the same budget (see TUNING_BUDGET),
minimising the mean front/rear RMSE over the same training references (ISO 8608 class B and
D roads, 30 and 50 km/h, seeds 101 and 202: never the benchmark's references) on the NOMINAL
rig with default imperfections and the bike (a run that trips scores 1 m). The values below are
the optimiser's output rounded to 3 significant digits.
"""

from __future__ import annotations

from dataclasses import replace

from rig_worker.controllers.spec import BacksteppingGains, ControllerSpec, PidGains

TUNING_BUDGET = (
    "differential_evolution(popsize=6, maxiter=12, seed=0, polish=False) ~ 6 x (12 + 1) x dim evaluations"
)

PID = ControllerSpec(
    name="pid",
    kind="pid",
    pid=PidGains(kp_v_m=4000.0, ki_v_m_s=0.0, kd_v_s_m=0.0, kff_v_s_m=15.7, derivative_cutoff_hz=100.0),
)

_BS = BacksteppingGains(
    k1_per_s=150.0,
    k2_per_s=150.0,
    k3_per_s=150.0,
    observer="eso",
    observer_hz=40.0,
    load_compensation=True,
    valve_tau_s=2.8e-3,
    command_filter_hz=60.0,
    desired_compensation=True,
)
_GAMMA = (0.05, 0.0, 0.05)

BACKSTEPPING = ControllerSpec(name="backstepping", kind="backstepping", backstepping=_BS)
ADAPTIVE = ControllerSpec(name="adaptive", kind="backstepping", backstepping=replace(_BS, gamma=_GAMMA))

# The law as printed (Eq. 15-16 with the NOTES.md derivation): x2 from a differentiator, the
# estimated x2 in the flow term, no valve-lag or load compensation; gains tuned like the others.
ADAPTIVE_PAPER_LAW = ControllerSpec(
    name="adaptive-paper-law",
    kind="backstepping",
    backstepping=BacksteppingGains(
        k1_per_s=150.0,
        k2_per_s=150.0,
        k3_per_s=150.0,
        gamma=_GAMMA,
        observer="diff",
        observer_hz=40.0,
        load_compensation=False,
        valve_tau_s=0.0,
        desired_compensation=False,
    ),
)

# The paper's Table 2 gains taken as SI at 1 kHz (k = 9800, 5000, 3600 1/s; Gamma = 700 in the
# units of f_i, i.e. gamma_i = 700 P_s^2 / f_i,nom^2): the error dynamics lie beyond the Nyquist
# rate and the loop diverges (NOTES.md); kept to show it, see docs/simulation.md.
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
        observer="diff",
        observer_hz=200.0,
        load_compensation=False,
        desired_compensation=False,
    ),
)

PRESETS: dict[str, ControllerSpec] = {
    s.name: s for s in (ADAPTIVE, BACKSTEPPING, PID, ADAPTIVE_PAPER_LAW, PAPER_GAINS)
}


def preset(name: str) -> ControllerSpec:
    """The named preset; ValueError listing the names otherwise."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(PRESETS)}") from None
