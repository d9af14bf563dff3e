"""The simulated rig as it was before issue 10 (double-rod cylinder, ideal valve, rigid wheel pan, ideal supply), for tests that hold
behaviour of that rig on purpose: controllers and identifiers derived for the symmetric cylinder.

`old_rig(**changes)` is `PlantParams` with the old default's keys (a plant-key option each, see
roadlab_core/rig_description.py); tests of the new default rig use `PlantParams()`.
"""

from __future__ import annotations

from typing import Any

from rig_worker.plant.params import PlantParams

OLD_DEFAULT: dict[str, Any] = {
    "double_rod": True,
    "tank_pressure_pa": 0.0,
    "hose_volume_m3": 0.0,
    "valve_null_bias": 0.0,
    "valve_null_drift": 0.0,
    "valve_threshold": 0.0,
    "valve_hysteresis": 0.0,
    "io_delay_fraction": 0.0,
    "position_latency_s": 0.0,
    "structural_mode_hz": 0.0,  # the pan rigid on the rod
    "rod_end_backlash_m": 0.0,
    "pump_flow_m3_s": 0.0,  # an ideal supply
}
OLD_DEFAULT_CLI: list[str] = [a for k, v in OLD_DEFAULT.items() for a in ("--plant", f"{k}={str(v).lower()}")]


def old_rig(**changes: Any) -> PlantParams:
    return PlantParams(**{**OLD_DEFAULT, **changes})


def old_adaptive() -> Any:
    """The `adaptive` preset as tuned for the double-rod rig (before issue 10's re-tuning), for the
    identifier tests that run on `old_rig()`: the re-tuned preset is tuned for the differential rig."""
    from rig_worker.controllers.presets import ADAPTIVE

    return ADAPTIVE.with_gains(
        k1_per_s=521.0,
        k2_per_s=661.0,
        k3_per_s=403.0,
        observer_hz=125.0,
        mass_factor=3.71,
        valve_tau_s=2.84e-3,
        gamma=(0.000317, 0.0, 0.181),
        bias_gamma=0.0,
        integral_per_s2=0.0,
        # the robustness remedies of the re-tuned preset off (they came later)
        command_filter_hz=60.0,
        pressure_filter_hz=0.0,
        theta_lo=(0.3, 0.0, 0.3),
        theta_sigma_per_s=0.0,
        deadzone_pa=0.0,
        theta_rate_max_per_s=0.0,
    )
