"""Fatigue: rainflow counting, pseudo-damage and Miner damage, damage-equivalent load, fatigue damage spectrum.

Pure numerics (numpy, scipy, rfcnt); errors are roadlab_core.errors.InvalidInput.
"""

from roadlab_core.fatigue.damage import (
    DEFAULT_N_EQ,
    DEFAULT_SLOPES,
    ChannelDamage,
    Woehler,
    channel_damage,
    damage_equivalent_range,
    k_key,
    miner_damage,
    pseudo_damage,
)
from roadlab_core.fatigue.fds import (
    DEFAULT_Q,
    FatigueDamageSpectrum,
    fatigue_damage_spectrum,
    sine_fds_closed_form,
)
from roadlab_core.fatigue.rainflow import (
    METHODS,
    RESIDUES,
    CountSettings,
    Matrix,
    RainflowCount,
    count_cycles,
    from_to_matrix,
    range_mean_matrix,
)

__all__ = [
    "DEFAULT_N_EQ",
    "DEFAULT_Q",
    "DEFAULT_SLOPES",
    "METHODS",
    "RESIDUES",
    "ChannelDamage",
    "CountSettings",
    "FatigueDamageSpectrum",
    "Matrix",
    "RainflowCount",
    "Woehler",
    "channel_damage",
    "count_cycles",
    "damage_equivalent_range",
    "fatigue_damage_spectrum",
    "from_to_matrix",
    "k_key",
    "miner_damage",
    "pseudo_damage",
    "range_mean_matrix",
    "sine_fds_closed_form",
]
