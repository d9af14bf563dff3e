"""The live view's scene logic: exaggerated motion, error colours, body pitch, abort only while a
run is in flight, idle again after a run, replay parsing (a real viser server on localhost)."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest

from rig_worker import live_view as lv


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _snapshot(front_mm: float, rear_mm: float, error_mm: float = 0.0) -> dict:
    n = 50
    t = np.arange(n) / 1000.0
    mid = 0.0625
    x = np.column_stack([np.full(n, mid + front_mm / 1e3), np.full(n, mid + rear_mm / 1e3)])
    ref = x - error_mm / 1e3
    return {
        "run_id": 3, "rig_name": "sim-x", "mid_stroke_m": mid, "stroke_m": 0.125, "wheelbase_m": 1.145,
        "fraction": 0.4, "elapsed_s": 2.0, "eta_s": 3.0,
        "metrics": {"front": {"rmse_m": 1e-3}, "rear": {"rmse_m": 1e-3}, "trip": None, "simulated_s": 2.0},
        "window": {"t_s": t, "ref_x_m": ref, "x_m": x},
    }  # fmt: skip


def _wait(predicate, timeout_s: float = 10.0) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, "live view did not get there"
        time.sleep(0.05)


def test_error_colour_runs_green_to_red() -> None:
    g = lv.error_colour(0.0)
    r = lv.error_colour(lv.ERROR_RED_M)
    assert g[1] > g[0] and r[0] > r[1]  # green, then red
    assert lv.error_colour(10 * lv.ERROR_RED_M) == r


def test_pitch_quaternion_is_a_unit_rotation_about_y() -> None:
    w, x, y, z = lv.pitch_quaternion(0.3)
    assert math.isclose(w * w + x * x + y * y + z * z, 1.0) and x == 0 and z == 0
    assert math.isclose(2 * math.atan2(y, w), 0.3)


def test_scene_follows_a_run_then_goes_idle(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(lv, "IDLE_AFTER_S", 0.6)
    view = lv.LiveView.start(host="127.0.0.1", port=_port())
    try:
        h = view.handles
        assert h.abort.visible is False  # idle: nothing to abort
        view.publish(_snapshot(front_mm=4.0, rear_mm=-2.0, error_mm=5.0))
        _wait(lambda: view.frames_rendered >= 1)
        assert h.abort.visible is True
        # front pan at 10 x 4 mm above its mid-stroke place, rear 10 x 2 mm below
        assert h.pans[0].position[2] == pytest.approx(lv.MOTION_EXAGGERATION * 0.004 - 0.0175, abs=1e-6)
        assert h.pans[1].position[2] == pytest.approx(-lv.MOTION_EXAGGERATION * 0.002 - 0.0175, abs=1e-6)
        assert tuple(h.pans[0].color) == lv.error_colour(0.005)  # 5 mm error: red
        # nose up: the body rotates about +y by minus the pitch angle
        pitch = math.atan2(lv.MOTION_EXAGGERATION * 0.006, 1.145)
        assert 2 * math.atan2(h.body.wxyz[2], h.body.wxyz[0]) == pytest.approx(-pitch, abs=1e-6)
        assert "motion drawn x10" in h.status.content and "run 3" in h.status.content
        _wait(lambda: h.abort.visible is False, timeout_s=5.0)  # no snapshot any more: idle
        assert "idle" in h.status.content and h.progress.value == 0.0
        assert h.pans[0].position[2] == pytest.approx(-0.0175)
        assert view.failure() is None
    finally:
        view.stop()


def test_each_run_gets_fresh_position_plots_in_the_same_place(monkeypatch: pytest.MonkeyPatch) -> None:
    """viser's uPlot carries its x-range from one data set to the next: a new run (or the idle view
    after one) empties the plots and changes their scale options, so the browser builds new charts
    whose x axis starts from the new data; the same run keeps its charts (a zoom survives updates)."""
    monkeypatch.setattr(lv, "IDLE_AFTER_S", 0.6)
    view = lv.LiveView.start(host="127.0.0.1", port=_port())
    try:
        h = view.handles
        handles = list(h.plots)
        first = _snapshot(1.0, 1.0)
        first["window"]["t_s"] = first["window"]["t_s"] + 30.0  # late in a long run
        view.publish(first)
        _wait(lambda: view.frames_rendered >= 1)
        run3 = [dict(p.scales) for p in h.plots]
        assert float(h.plots[0].data[0][0]) == pytest.approx(30.0)
        _wait(lambda: h.abort.visible is False, timeout_s=5.0)  # idle: plots emptied, charts rebuilt
        assert all(p.data[0].size == 1 for p in h.plots)
        assert [dict(p.scales) for p in h.plots] != run3
        nxt = _snapshot(2.0, 2.0)
        nxt["run_id"] = 4
        view.publish(nxt)
        _wait(lambda: view.frames_rendered >= 2)
        assert float(h.plots[0].data[0][0]) == 0.0 and float(h.plots[0].data[0][-1]) < 0.1
        run4 = [dict(p.scales) for p in h.plots]
        assert all(p["x"]["time"] is False for p in run4)  # seconds, never dates
        # the same run again keeps its charts; the plots stay the same elements throughout
        view.publish(_snapshot(2.0, 2.0) | {"run_id": 4})
        _wait(lambda: view.frames_rendered >= 3)
        assert [dict(p.scales) for p in h.plots] == run4
        assert all(a is b for a, b in zip(h.plots, handles, strict=True))
        assert view.failure() is None
    finally:
        view.stop()


def test_run_channels_csv_parsed_for_replay() -> None:
    text = "t [s],ref_x_front [m],ref_x_rear [m],x_front [m],x_rear [m]\n0,0.06,0.061,0.0601,0.0611\n0.001,0.062,0.063,0.0621,0.0631\n"
    ch = lv.parse_run_channels_csv(text)
    assert set(ch) == {"t", "ref_x_front", "ref_x_rear", "x_front", "x_rear"}
    np.testing.assert_allclose(ch["x_rear"], [0.0611, 0.0631])
