"""The worker's live view (viser): both actuators and the bike in 3D, tracking plots, status, abort.

viser is a view, never the clock: the loop calls `publish(snapshot)`, which only swaps a
one-slot mailbox and never blocks; a daemon thread turns the newest snapshot into scene
and GUI updates at most `max_rate_hz` times per second. GUI callbacks only set flags
(the abort button calls `on_abort`, which sets an event the loop reads between chunks).
Binds 127.0.0.1 unless told otherwise.
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

log = logging.getLogger("roadlab.worker.live_view")

PLOT_POINTS = 400  # points per plotted series after decimation
BIKE_HEIGHT_M = 0.35  # wheel hub above the wheel pan [m], for the sketch only


@dataclass
class _Handles:
    actuator_rods: list[Any]
    ref_markers: list[Any]
    bike: Any
    wheels: list[Any]
    status: Any
    progress: Any
    plots: list[Any]
    abort: Any


def decimate(t: np.ndarray, y: np.ndarray, max_points: int = PLOT_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Min/max envelope decimation of (n,) t and (n, k) y to about max_points rows (peaks kept)."""
    n = t.shape[0]
    if n <= max_points:
        return t, y
    buckets = max_points // 2
    edges = np.linspace(0, n, buckets + 1).astype(int)
    idx = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if b <= a:
            continue
        seg = y[a:b, 0]
        i_min, i_max = a + int(np.argmin(seg)), a + int(np.argmax(seg))
        idx.extend(sorted((i_min, i_max)))
    sel = np.array(idx)
    return t[sel], y[sel]


class LiveView:
    """viser server + a render thread; `publish` is the only thing the loop calls."""

    def __init__(self, server: Any, max_rate_hz: float = 10.0) -> None:
        self.server = server
        self.max_rate_hz = max_rate_hz
        self.on_abort: Callable[[], None] | None = None
        self._slot: dict[str, Any] | None = None
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._failure: BaseException | None = None
        self.frames_rendered = 0
        self.handles = self._build_gui()
        self._thread = threading.Thread(target=self._render_loop, name="live-view", daemon=True)
        self._thread.start()

    @classmethod
    def start(cls, host: str = "127.0.0.1", port: int = 8080) -> LiveView:
        import viser

        server = viser.ViserServer(host=host, port=port, label="RoadLab rig worker", verbose=False)
        log.info("live view on http://%s:%d", host, port)
        return cls(server)

    # ---- the loop's side ----------------------------------------------------------------------
    def publish(self, snapshot: dict[str, Any]) -> None:
        """Hand over the newest snapshot; older unrendered ones are dropped. Never blocks on viser."""
        with self._lock:
            self._slot = snapshot
        self._wake.set()

    def failure(self) -> BaseException | None:
        return self._failure

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=2.0)
        with contextlib.suppress(Exception):  # already down
            self.server.stop()

    # ---- GUI --------------------------------------------------------------------------------
    def _build_gui(self) -> _Handles:
        from viser import uplot

        s = self.server
        s.scene.set_up_direction("+z")
        rods, markers, wheels = [], [], []
        for name, x_pos in (("front", 0.6), ("rear", -0.6)):
            s.scene.add_cylinder(
                f"/rig/{name}/barrel",
                radius=0.05,
                height=0.125,
                color=(120, 120, 130),
                wxyz=(1.0, 0.0, 0.0, 0.0),
                position=(x_pos, 0.0, -0.0625),
            )
            rods.append(
                s.scene.add_box(
                    f"/rig/{name}/pan",
                    color=(40, 90, 200),
                    dimensions=(0.2, 0.15, 0.02),
                    position=(x_pos, 0.0, 0.0),
                )
            )
            markers.append(
                s.scene.add_box(
                    f"/rig/{name}/reference",
                    color=(240, 160, 20),
                    dimensions=(0.22, 0.17, 0.004),
                    opacity=0.5,
                    position=(x_pos, 0.0, 0.0),
                )
            )
            wheels.append(
                s.scene.add_cylinder(
                    f"/bike/{name}_wheel",
                    radius=0.2,
                    height=0.1,
                    color=(30, 30, 30),
                    wxyz=(0.7071068, 0.7071068, 0.0, 0.0),
                    position=(x_pos, 0.0, 0.2),
                )
            )
        bike = s.scene.add_line_segments(
            "/bike/frame",
            points=np.zeros((3, 2, 3), dtype=np.float32),
            colors=(200, 30, 30),
            thickness=0.03,
        )
        status = s.gui.add_markdown("**idle**: waiting for a run")
        progress = s.gui.add_progress_bar(0.0)
        abort = s.gui.add_button("Abort run (fade out)", color="red")

        @abort.on_click
        def _(_event: Any) -> None:  # only sets a flag; the loop fades out
            if self.on_abort is not None:
                self.on_abort()

        plots = []
        empty = (np.zeros(1), np.zeros(1), np.zeros(1))
        for name in ("front", "rear"):
            plots.append(
                s.gui.add_uplot(
                    data=empty,
                    series=(
                        uplot.Series(label="t [s]"),
                        uplot.Series(label=f"{name} x_ref [mm]", stroke="orange", width=1),
                        uplot.Series(label=f"{name} x [mm]", stroke="blue", width=1),
                    ),
                    title=f"{name} actuator position",
                    aspect=2.0,
                )
            )
        return _Handles(rods, markers, bike, wheels, status, progress, plots, abort)

    def _render_loop(self) -> None:
        try:
            while not self._stop.is_set():
                self._wake.wait()
                self._wake.clear()
                with self._lock:
                    snap, self._slot = self._slot, None
                if snap is not None:
                    self._render(snap)
                    self.frames_rendered += 1
                self._stop.wait(1.0 / self.max_rate_hz)
        except BaseException as exc:  # reported to the worker, which stops (failed side task)
            self._failure = exc
            log.error("live view failed: %s", exc)

    def _render(self, snap: dict[str, Any]) -> None:
        w = snap["window"]
        h = self.handles
        if w["t_s"].shape[0] == 0:
            return
        mid = snap["mid_stroke_m"]
        half = snap["wheelbase_m"] / 2.0
        x_now = w["x_m"][-1] - mid  # displacement about mid-stroke [m]
        ref_now = w["ref_x_m"][-1] - mid
        xs = (half, -half)
        trip = snap["metrics"].get("trip")
        with self.server.atomic():
            for i in range(2):
                h.actuator_rods[i].position = (xs[i], 0.0, float(x_now[i]))
                h.ref_markers[i].position = (xs[i], 0.0, float(ref_now[i]))
                h.wheels[i].position = (xs[i], 0.0, float(x_now[i]) + 0.2)
            hub_f = np.array([half, 0.0, float(x_now[0]) + BIKE_HEIGHT_M])
            hub_r = np.array([-half, 0.0, float(x_now[1]) + BIKE_HEIGHT_M])
            seat = 0.5 * (hub_f + hub_r) + np.array([0.0, 0.0, 0.35])
            h.bike.points = np.array([[hub_r, hub_f], [hub_r, seat], [seat, hub_f]], dtype=np.float32)
            h.progress.value = float(100.0 * snap["fraction"])
            m = snap["metrics"]
            eta = snap["eta_s"]
            h.status.content = (
                f"**run {snap['run_id']}** on `{snap['rig_name']}`: {100 * snap['fraction']:.1f} %, "
                f"simulated {m.get('simulated_s', 0.0):.2f} s, elapsed {snap['elapsed_s']:.1f} s"
                + (f", ETA {eta:.1f} s" if eta is not None else "")
                + f"  \nRMSE front {1e3 * m['front']['rmse_m']:.2f} mm, rear {1e3 * m['rear']['rmse_m']:.2f} mm"
                + (f"  \n**TRIP: {trip}**" if trip else "")
            )
            for i in range(2):
                y = np.stack([w["ref_x_m"][:, i] - mid, w["x_m"][:, i] - mid], axis=1) * 1e3
                t, yd = decimate(w["t_s"], y)
                h.plots[i].data = (t, yd[:, 0], yd[:, 1])
