"""The udp backend's warm-up runs the controller the runs use (the default preset, or the one it is told)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from rig_worker.backends import udp
from rig_worker.controllers import layout as L
from rig_worker.controllers.presets import DEFAULT, preset


@pytest.fixture
def ticks(monkeypatch: pytest.MonkeyPatch) -> list[tuple[int, np.ndarray]]:
    seen: list[tuple[int, np.ndarray]] = []

    def fake_tick(*args: Any) -> int:
        seen.append((int(args[4]), np.array(args[5])))
        return 0

    monkeypatch.setattr(udp, "link_tick", fake_tick)
    return seen


def _built(name: str) -> tuple[int, np.ndarray]:
    kind, params, _ = preset(name).build(udp.datasheet_of({}), 1e-3)
    return kind, params


@pytest.mark.parametrize("name", [None, "pid", "backstepping", "adaptive", "pid-dp"])
def test_warm_up_ticks_the_controller_of_the_runs(
    ticks: list[tuple[int, np.ndarray]], name: str | None
) -> None:
    backend = udp.UdpRigBackend("127.0.0.1:9")
    if name is None:
        backend.warm_up()
    else:
        backend.warm_up(name)
    kind, params = _built(name or DEFAULT)
    assert len(ticks) == 1
    assert ticks[0][0] == kind
    np.testing.assert_array_equal(ticks[0][1], params)


def test_warm_up_uses_the_runs_gains(ticks: list[tuple[int, np.ndarray]]) -> None:
    udp.UdpRigBackend("127.0.0.1:9").warm_up("backstepping", {"k1_per_s": 123.0})
    assert ticks[0][0] == L.KIND_BACKSTEPPING
    assert ticks[0][1][0, L.BS_K1] == 123.0
