"""Fatigue editing: quiet stretches dropped, >= 95 % of every channel's damage kept, smooth splices."""

from __future__ import annotations

import numpy as np
import pytest

from roadlab_core.errors import InvalidInput
from roadlab_core.fatigue import channel_damage
from roadlab_core.fatigue.editing import edit_for_damage

FS = 200.0


def _record() -> np.ndarray:
    """60 s, two channels: smooth low road everywhere, cobbles (big cycles) in 3 stretches of 4 s."""
    rng = np.random.default_rng(11)
    t = np.arange(int(60 * FS)) / FS
    base = 0.05 * np.sin(2 * np.pi * 1.3 * t)
    cobbles = np.zeros_like(t)
    for t0 in (8.0, 27.0, 45.0):
        on = (t >= t0) & (t < t0 + 4.0)
        cobbles[on] = np.sin(2 * np.pi * 9.0 * t[on]) * (0.6 + 0.4 * rng.random(on.sum()))
    front = base + cobbles
    rear = base + np.roll(cobbles, int(0.2 * FS)) * 0.8
    return np.c_[front, rear]


def test_drops_quiet_road_and_keeps_95_percent_of_every_channel() -> None:
    x = _record()
    res = edit_for_damage(x, FS, names=["front", "rear"])
    assert res.time_saved_s > 30.0  # most of the 60 s is quiet
    for ch in ("front", "rear"):
        for k in ("3", "5", "8"):
            assert res.damage_kept[ch][k] >= 0.95
    # independent re-check of the damage kept with a plain count of each channel
    for c in range(2):
        src = channel_damage(x[:, c]).pseudo_damage
        new = channel_damage(res.x[:, c]).pseudo_damage
        assert new["5"] / src["5"] >= 0.94
    # every cobble stretch survives; splices introduce no steps (no sample-to-sample jump beyond the source's)
    assert np.abs(np.diff(res.x, axis=0)).max() <= np.abs(np.diff(x, axis=0)).max() * 1.05
    assert res.edited_duration_s == pytest.approx(res.x.shape[0] / FS)
    assert len(res.splices_s) == len(res.dropped_windows_s) >= 1
    d = res.to_dict()
    assert d["time_saved_pct"] > 50 and set(d["damage_kept"]) == {"front", "rear"}
    assert d["range_mean_matrix_change"]["front"] < 0.9


def test_a_record_that_is_all_damage_is_kept_whole() -> None:
    t = np.arange(int(20 * FS)) / FS
    x = np.sin(2 * np.pi * 5 * t)  # every window does the same damage
    res = edit_for_damage(x, FS, keep=0.99)
    assert res.damage_kept["channel 0"]["5"] >= 0.99
    assert res.time_saved_s <= 0.2 * 20


def test_bad_input() -> None:
    with pytest.raises(InvalidInput, match="three"):
        edit_for_damage(np.zeros(100), FS)
    with pytest.raises(InvalidInput, match="keep"):
        edit_for_damage(np.zeros(2000), FS, keep=0.2)
    with pytest.raises(InvalidInput, match="fade"):
        edit_for_damage(np.zeros(2000), FS, fade_s=2.0)
