"""Named controller presets: the tuned defaults (with how they were obtained) and the paper's gains.

Tuning method (the same for every tuned preset: `benchmarks/tune_controllers.py`): scipy
`differential_evolution` over the log of the listed gains (seed 0, no polish), the same budget
of closed-loop evaluations per controller (TUNING_BUDGET), minimising a ROBUST objective: the
mean plus the worst case, halved, of a per-run cost (relative RMSE, plus a penalty on u_rms
above 1.5 x the perfect feed-forward command, i.e. limit cycling; 10+ for a supervisor trip)
over the training references (ISO 8608 class B at 50 km/h seed 101 and class D at 30 km/h seed
202, 5 s each) on six training rigs, the grid bulk modulus {x0.6, x0.8, x1.0} x valve gain
{x0.8, x1.25}, default imperfections and the bike. Never the benchmark's references; the
benchmark's rig (x0.7, x1.2) lies inside the grid's region but is not a grid point. Values are
the optimiser's output rounded to 3 significant digits (TUNED_ON records the run).

Presets:
  adaptive           the paper's law (Eq. 8-16, NOTES.md derivation) with normalised estimates,
                     projection, exact sign(u), x2 from a differentiating filter, a tuned
                     valve-lag lead and effective mass, and beside it the on-line identifier of
                     the physical f1, f2, f3 (its estimates are the ones recorded): the default
  adaptive-identified  the same law fed by the identifier's estimates, Eq. 16 adapting
                     corrections of them (tuned separately; tracks worse, see docs/simulation.md)
  backstepping       the same law with adaptation off (ablation)
  adaptive-extended  + extended-state observer (velocity and load force), load compensation,
                     desired-trajectory flow compensation and valve-lag compensation
  pid                PID with velocity feed-forward, the industry baseline
  paper-gains        Table 2's gains taken as SI at 1 kHz (diverges: see docs/simulation.md)
"""

from __future__ import annotations

from dataclasses import replace

from rig_worker.controllers.spec import BacksteppingGains, ControllerSpec, PidGains

TUNING_BUDGET = 1800  # closed-loop evaluations per controller, each over 2 references x 6 rigs
TUNED_ON = "benchmarks/tune_controllers.py --budget 1800 (robust grid objective, 5 s references); objectives: pid 0.0423, backstepping 0.0318, adaptive 0.0199, adaptive-identified 0.0284, adaptive-extended 0.0622"

PID = ControllerSpec(
    name="pid",
    kind="pid",
    pid=PidGains(kp_v_m=4560.0, ki_v_m_s=56.2, kd_v_s_m=6.73, kff_v_s_m=15.8, derivative_cutoff_hz=396.0),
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
        k1_per_s=755.0,
        k2_per_s=667.0,
        k3_per_s=574.0,
        observer_hz=18.7,
        mass_factor=2.91,
        valve_tau_s=0.495e-3,
    ),
)

# the default: the paper's law adapting by Eq. 16 (tuned), with the on-line identifier beside it
# estimating the physical f1, f2, f3 (it does not feed the law: see docs/simulation.md)
ADAPTIVE = ControllerSpec(
    name="adaptive",
    kind="backstepping",
    backstepping=replace(
        _PAPER_STRUCTURE,
        k1_per_s=521.0,
        k2_per_s=661.0,
        k3_per_s=403.0,
        observer_hz=125.0,
        mass_factor=3.71,
        valve_tau_s=2.84e-3,
        gamma=(0.000317, 0.0, 0.181),
        identifier=True,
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
# f_i, i.e. gamma_i = 700 P_s^2 / f_i,nom^2): error dynamics beyond the Nyquist rate (NOTES.md).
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
