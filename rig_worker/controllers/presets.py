"""Named controller presets: the tuned defaults (with how they were obtained) and the paper's gains.

Tuning method (the same for every tuned preset: `benchmarks/tune_controllers.py`): scipy
`differential_evolution` over the log of the listed gains, the same budget of closed-loop
evaluations per controller (TUNING_BUDGET), minimising the mean relative RMSE over the same
training references (ISO 8608 class B at 50 km/h seed 101 and class D at 30 km/h seed 202,
10 s each) on three training rigs (nominal; bulk modulus x0.85 with valve gain x0.8 and x1.2,
the design uncertainty of the valve gain), default imperfections and the bike. Never the benchmark's references or its mismatch. Values are the
optimiser's output rounded to 3 significant digits (TUNED_ON records the run).

Presets:
  adaptive           the paper's law (Eq. 8-16, NOTES.md derivation) with normalised estimates,
                     projection, exact sign(u), x2 from a differentiating filter, a tuned
                     valve-lag lead and effective mass: the default
  backstepping       the same law with adaptation off (ablation)
  adaptive-extended  + extended-state observer (velocity and load force), load compensation,
                     desired-trajectory flow compensation and valve-lag compensation
  pid                PID with velocity feed-forward, the industry baseline
  paper-gains        Table 2's gains taken as SI at 1 kHz (diverges: see docs/simulation.md)
"""

from __future__ import annotations

from dataclasses import replace

from rig_worker.controllers.spec import BacksteppingGains, ControllerSpec, PidGains

TUNING_BUDGET = 600  # closed-loop evaluations per controller, each over 2 references x 3 rigs
TUNED_ON = "benchmarks/tune_controllers.py (budget 600, mass_factor in [0.3, 4]); objectives: pid 0.0297, backstepping 0.0217, adaptive 0.0183, adaptive-extended 0.0383"

PID = ControllerSpec(
    name="pid",
    kind="pid",
    pid=PidGains(kp_v_m=4880.0, ki_v_m_s=229.0, kd_v_s_m=7.07, kff_v_s_m=14.4, derivative_cutoff_hz=382.0),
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
        k1_per_s=504.0,
        k2_per_s=477.0,
        k3_per_s=864.0,
        observer_hz=43.6,
        mass_factor=3.20,
        valve_tau_s=1.84e-3,
    ),
)

ADAPTIVE = ControllerSpec(
    name="adaptive",
    kind="backstepping",
    backstepping=replace(
        _PAPER_STRUCTURE,
        k1_per_s=342.0,
        k2_per_s=637.0,
        k3_per_s=867.0,
        observer_hz=66.1,
        mass_factor=2.55,
        valve_tau_s=4.30e-3,
        gamma=(0.000350, 0.0, 0.217),
    ),
)

ADAPTIVE_EXTENDED = ControllerSpec(
    name="adaptive-extended",
    kind="backstepping",
    backstepping=BacksteppingGains(
        k1_per_s=241.0,
        k2_per_s=268.0,
        k3_per_s=175.0,
        gamma=(0.245, 0.0, 0.000732),
        observer="eso",
        observer_hz=88.3,
        mass_factor=3.73,
        load_compensation=True,
        valve_tau_s=3.51e-3,
        command_filter_hz=127.0,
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
    s.name: s for s in (ADAPTIVE, BACKSTEPPING, PID, ADAPTIVE_EXTENDED, PAPER_GAINS)
}


def preset(name: str) -> ControllerSpec:
    """The named preset; ValueError listing the names otherwise."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(PRESETS)}") from None
