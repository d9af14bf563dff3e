"""The drive-iteration driver's rig side: drives are shaped and pre-flighted like any reference, refusals say why."""

from __future__ import annotations

import numpy as np
import pytest

from rig_worker.controllers.presets import preset
from rig_worker.drive_iteration import IterationSettings, RunRefused, SimulatedRig
from rig_worker.plant.params import PlantParams
from roadlab_core.errors import InvalidInput
from roadlab_core.iteration.plan import band_limited_noise
from roadlab_core.signal.envelope import envelope_for_plant


def _rig() -> SimulatedRig:
    return SimulatedRig(
        PlantParams(double_rod=False), preset("pid"), envelope_for_plant({"double_rod": False})
    )


def test_a_drive_beyond_the_stroke_or_the_velocity_is_refused_before_the_rig_moves():
    rig = _rig()
    t = np.arange(5000) / 1000.0
    too_far = np.stack([0.08 * np.sin(2 * np.pi * 0.5 * t)] * 2, axis=1)  # 80 mm about mid-stroke
    with pytest.raises(RunRefused, match="not rig-safe"):
        rig.play(too_far)
    too_fast = np.stack([0.01 * np.sin(2 * np.pi * 8.0 * t)] * 2, axis=1)  # 0.5 m/s
    with pytest.raises(RunRefused, match="velocity"):
        rig.play(too_fast)
    assert rig.runs == []


def test_a_played_drive_returns_the_named_response_channels():
    rig = _rig()
    t = np.arange(4000) / 1000.0
    drive = np.stack(
        [0.004 * np.sin(2 * np.pi * 2.0 * t), 0.004 * np.sin(2 * np.pi * 2.0 * (t - 0.1))], axis=1
    )
    run = rig.play(drive, "probe")
    assert run.response.shape == (4000, 2)
    # 2 Hz, 4 mm: the axles move with the pans, about (2 pi 2)^2 x 4 mm = 0.63 m/s^2 amplitude mid-run
    mid = run.response[1500:2500, 0]
    assert 0.3 < np.max(np.abs(mid)) < 1.2


def test_noise_is_band_limited_with_the_asked_rms():
    x = band_limited_noise(20_000, 1000.0, (0.3, 40.0), (0.002, 0.004), seed=3)
    np.testing.assert_allclose(np.sqrt(np.mean(x**2, axis=0)), [0.002, 0.004], rtol=1e-12)
    spec = np.abs(np.fft.rfft(x, axis=0))
    f = np.fft.rfftfreq(20_000, 1e-3)
    assert np.max(spec[f > 40.0]) < 1e-9 * np.max(spec)
    assert abs(np.corrcoef(x.T)[0, 1]) < 0.05  # independent per actuator


@pytest.mark.parametrize(
    ("changes", "needle"),
    [
        ({"channels": ("wheel_speed",)}, "wheel_speed"),
        ({"alpha": 0.0}, "alpha"),
        ({"band_hz": (0.1, 30.0)}, "bands"),
        ({"identification_s": 1.0}, "identification_s"),
    ],
)
def test_settings_are_checked(changes, needle):
    with pytest.raises(InvalidInput, match=needle):
        IterationSettings(**changes)
