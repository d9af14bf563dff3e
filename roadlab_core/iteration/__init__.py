"""Drive iteration: MIMO FRF identification, regularised inverse, iterative drive correction and response scores.

Pure numerics (numpy, scipy; pseudo-damage from roadlab_core.fatigue), as the commercial
remote-parameter-control tools do it (MTS RPC, Siemens TWR): identify H from drive/response
pairs, invert it with regularisation, and correct the drive by alpha Z (target - response).
"""

from roadlab_core.iteration.frf import FrfEstimate, estimate_frf, merge_frf
from roadlab_core.iteration.inverse import (
    METHODS,
    InverseModel,
    band_weight,
    inverse_from_h,
    regularised_inverse,
)
from roadlab_core.iteration.scores import (
    ChannelScores,
    SpragueGeers,
    damage_ratios,
    psd_band_ratios,
    relative_rms_error,
    rms_ratio,
    score_channel,
    sprague_geers,
    trac,
)
from roadlab_core.iteration.update import (
    DriveLimits,
    DriveStep,
    IterationResult,
    IterationStep,
    StopRules,
    drive_update,
    iterate,
    limit_step,
)

__all__ = [
    "METHODS",
    "ChannelScores",
    "DriveLimits",
    "DriveStep",
    "FrfEstimate",
    "InverseModel",
    "IterationResult",
    "IterationStep",
    "SpragueGeers",
    "StopRules",
    "band_weight",
    "damage_ratios",
    "drive_update",
    "estimate_frf",
    "inverse_from_h",
    "iterate",
    "limit_step",
    "merge_frf",
    "psd_band_ratios",
    "regularised_inverse",
    "relative_rms_error",
    "rms_ratio",
    "score_channel",
    "sprague_geers",
    "trac",
]
