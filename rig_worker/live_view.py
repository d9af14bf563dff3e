"""The worker's live view (viser): the two-poster rig and the motorcycle in 3D, tracking plots,
status, abort while a run is in flight, replay of a stored run.

viser is a view, never the clock: the loop calls `publish(snapshot)`, which only swaps a
one-slot mailbox and never blocks; a daemon thread turns the newest snapshot into scene
and GUI updates at most `max_rate_hz` times per second. GUI callbacks only set flags
(the abort button calls `on_abort`, which sets an event the loop reads between chunks).
Binds 127.0.0.1 unless told otherwise.

The scene: the rig's base, per actuator a cylinder barrel, its rod and the wheel pan (coloured
green to red by the tracking error |x - x_ref|, 0 to ERROR_RED_M) with a translucent ghost at the
reference position; the motorcycle's wheels standing on the pans and its body (frame, tank, seat,
fork, swing arm) following heave and pitch. Motions about mid-stroke are drawn MOTION_EXAGGERATION
times larger than they are (5 mm of travel would be invisible next to a 1.2 m motorcycle); the
status line says so. After IDLE_AFTER_S without a snapshot the view returns to idle (abort hidden,
plots and colours cleared).
"""

from __future__ import annotations

import contextlib
import csv
import io
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

log = logging.getLogger("roadlab.worker.live_view")

PLOT_POINTS = 400  # points per plotted series after decimation
MOTION_EXAGGERATION = 10.0  # displayed motion = this x the real motion about mid-stroke [-]
ERROR_RED_M = 0.005  # tracking error shown fully red [m]; 0 is green
IDLE_AFTER_S = 5.0  # no snapshot for this long: the run is over, the view goes idle [s]
WHEEL_RADIUS_M = 0.23  # 12-inch wheel with tyre (Honda Monkey 125)
PAN_TOP_M = 0.0  # wheel pan top at mid-stroke, scene height [m]
BODY_ABOVE_HUB_M = 0.32  # frame centre above the hub line [m]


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
    pans: list[Any]
    body: Any
    seat: Any
    tank: Any
    replay_id: Any
    replay: Any


# Two equivalent x scales (seconds, not dates; auto-ranged): switching between them rebuilds a plot's chart.
_X_SCALES: tuple[dict[str, Any], dict[str, Any]] = (
    {"x": {"time": False}},
    {"x": {"time": False, "auto": True}},
)


def error_colour(error_m: float) -> tuple[int, int, int]:
    """Green (0) through yellow to red (>= ERROR_RED_M) for a tracking error [m]."""
    f = min(abs(error_m) / ERROR_RED_M, 1.0)
    if f < 0.5:
        return (int(40 + 2 * f * 200), 170, 60)
    return (230, int(170 - 2 * (f - 0.5) * 150), 50)


def pitch_quaternion(angle_rad: float) -> tuple[float, float, float, float]:
    """wxyz of a rotation about +y (x towards -z for a positive angle)."""
    return (math.cos(angle_rad / 2.0), 0.0, math.sin(angle_rad / 2.0), 0.0)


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


def parse_run_channels_csv(text: str) -> dict[str, np.ndarray]:
    """The server's run channels CSV (``t [s],ref_x_front [m],...``) as arrays keyed by channel name."""
    reader = csv.reader(io.StringIO(text))
    header = [h.split(" [")[0] for h in next(reader)]
    rows = np.array([[float(v) for v in row] for row in reader if row], dtype=np.float64)
    return {name: rows[:, j] for j, name in enumerate(header)}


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
        self.server_url: str | None = None  # for replays of stored runs (set by the worker CLI)
        self.server_token: str | None = None  # the worker's token: it may read stored runs
        self._last_live: float | None = None  # monotonic time of the last snapshot of a live run
        self._last_any: float | None = None
        self._idle = True
        self._plots_for: tuple[int, bool] | None = None  # the run the position plots show
        self._scale_variant = 0  # which of _X_SCALES the plots use (flipped to rebuild the charts)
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
            self._last_live = time.monotonic()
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
        s = self.server
        s.scene.set_up_direction("+z")
        # presentation only: a viser without one of these calls still shows the scene
        with contextlib.suppress(Exception):
            s.initial_camera.position = (1.55, -2.05, 0.75)
            s.initial_camera.look_at = (0.0, 0.0, 0.15)
        with contextlib.suppress(Exception):
            s.scene.configure_fog(near=20.0, far=60.0, enabled=False)
        # Lights of our own, no environment map: in software WebGL (SwiftShader: lab PCs without a
        # GPU, the headless tests) the image-based light washed every colour out to near white.
        # An ambient + sky/ground fill keeps the unlit faces readable, a key light from the camera's
        # side and a weaker one from behind give the shapes their edges.
        with contextlib.suppress(Exception):
            s.scene.configure_environment_map(None)
        with contextlib.suppress(Exception):
            s.scene.add_light_ambient("/light/ambient", intensity=0.55)
            s.scene.add_light_hemisphere(
                "/light/sky", sky_color=(235, 240, 255), ground_color=(90, 80, 70), intensity=0.9
            )
            s.scene.add_light_directional("/light/key", intensity=1.6, position=(2.0, -3.0, 3.0))
            s.scene.add_light_directional("/light/back", intensity=0.6, position=(-2.0, 2.5, 2.0))
        s.scene.add_box(
            "/rig/base", color=(72, 80, 92), dimensions=(2.2, 0.9, 0.05), position=(0.0, 0.0, -0.62)
        )
        rods, markers, wheels, pans = [], [], [], []
        for name, x_pos in (("front", 0.5725), ("rear", -0.5725)):
            s.scene.add_cylinder(
                f"/rig/{name}/barrel",
                radius=0.06,
                height=0.32,
                color=(45, 85, 140),  # hydraulic cylinder: painted steel blue
                position=(x_pos, 0.0, -0.43),
            )
            rods.append(
                s.scene.add_cylinder(
                    f"/rig/{name}/rod",
                    radius=0.028,
                    height=0.3,
                    color=(215, 218, 225),  # chromed piston rod
                    position=(x_pos, 0.0, -0.17),
                )
            )
            pans.append(
                s.scene.add_box(
                    f"/rig/{name}/pan",
                    color=(40, 170, 60),
                    dimensions=(0.42, 0.3, 0.035),
                    position=(x_pos, 0.0, -0.0175),
                )
            )
            markers.append(
                s.scene.add_box(
                    f"/rig/{name}/reference",
                    color=(240, 160, 20),
                    dimensions=(0.46, 0.34, 0.006),
                    opacity=0.45,
                    position=(x_pos, 0.0, 0.0),
                )
            )
            s.scene.add_label(f"/rig/{name}/label", f"{name} actuator", position=(x_pos, -0.3, -0.25))
            wheels.append(
                s.scene.add_cylinder(
                    f"/bike/{name}_wheel",
                    radius=WHEEL_RADIUS_M,
                    height=0.11,
                    color=(28, 28, 30),
                    wxyz=(0.7071068, 0.7071068, 0.0, 0.0),
                    position=(x_pos, 0.0, WHEEL_RADIUS_M),
                )
            )
            # the rim, so a wheel reads as a wheel (a child of the tyre: it moves with it)
            s.scene.add_cylinder(
                f"/bike/{name}_wheel/rim",
                radius=0.62 * WHEEL_RADIUS_M,
                height=0.118,
                color=(190, 192, 198),
            )
        body = s.scene.add_box(
            "/bike/body", color=(200, 30, 40), dimensions=(0.62, 0.16, 0.16), position=(0.0, 0.0, 0.55)
        )
        tank = s.scene.add_box(
            "/bike/tank", color=(220, 40, 50), dimensions=(0.32, 0.24, 0.14), position=(0.15, 0.0, 0.66)
        )
        seat = s.scene.add_box(
            "/bike/seat", color=(35, 35, 38), dimensions=(0.5, 0.22, 0.06), position=(-0.25, 0.0, 0.68)
        )
        bike = s.scene.add_line_segments(
            "/bike/fork_and_swingarm",
            points=np.zeros((3, 2, 3), dtype=np.float32),
            colors=(170, 170, 180),
            thickness=0.025,
        )
        status = s.gui.add_markdown("**idle**: waiting for a run")
        progress = s.gui.add_progress_bar(0.0)
        abort = s.gui.add_button("Abort run (fade out)", color="red", visible=False)

        @abort.on_click
        def _(_event: Any) -> None:  # only sets a flag; the loop fades out
            if self.on_abort is not None:
                self.on_abort()

        s.gui.add_markdown(
            f"Motion is drawn **x{MOTION_EXAGGERATION:g}**; pans turn green to red with the tracking "
            f"error (0 to {ERROR_RED_M * 1e3:g} mm); the orange ghost is the reference."
        )
        plots = [self._new_plot(name) for name in ("front", "rear")]
        replay_id = s.gui.add_number("Replay run #", initial_value=1, min=1, step=1)
        replay = s.gui.add_button("Replay stored run")

        @replay.on_click
        def _(_event: Any) -> None:
            self.request_replay(int(replay_id.value))

        return _Handles(
            rods,
            markers,
            bike,
            wheels,
            status,
            progress,
            plots,
            abort,
            pans,
            body,
            seat,
            tank,
            replay_id,
            replay,
        )

    def _new_plot(self, name: str) -> Any:
        """A position plot of one actuator (x_ref and x about mid-stroke against t in seconds)."""
        from viser import uplot

        empty = (np.zeros(1), np.zeros(1), np.zeros(1))
        return self.server.gui.add_uplot(
            data=empty,
            series=(
                uplot.Series(label="t [s]"),
                uplot.Series(label="x_ref [mm]", stroke="#e07000", width=2),
                uplot.Series(label="x [mm]", stroke="#0b57d0", width=1.25),
            ),
            scales=_X_SCALES[0],
            # about mid-stroke; ticks 16 px apart and a taller plot: at uPlot's default spacing a few mm of
            # road showed a single "0" tick, so the amplitude could not be read off the view
            axes=({"label": "t [s]"}, {"label": "x [mm]", "space": 16, "size": 44}),
            title=f"{name} actuator position",
            aspect=1.5,
        )

    def _reset_plots(self) -> None:
        """Empty plots whose x-range starts afresh. viser's uPlot carries a plot's x-range (relative
        to its data) from one data set to the next, which kept the last run's range in the next run;
        new scale options make the browser build a new chart in the same place (removing the plot and
        adding another instead left it zero-wide in a connected browser)."""
        self._scale_variant = 1 - self._scale_variant
        empty = (np.zeros(1), np.zeros(1), np.zeros(1))
        with self.server.atomic():
            for p in self.handles.plots:
                p.scales = _X_SCALES[self._scale_variant]
                p.data = empty

    # ---- replay of a stored run ------------------------------------------------------------------
    def request_replay(self, run_id: int) -> None:
        """Play a stored run's channels (GET /api/runs/{id}/channels) through the view, in real time."""
        if self.server_url is None:
            self._set_status("replay needs the server URL (the worker sets it)")
            return
        if self._live_active():
            self._set_status("a run is in flight: replay after it")
            return
        threading.Thread(target=self._replay, args=(run_id,), name="live-view-replay", daemon=True).start()

    def _replay(self, run_id: int) -> None:
        import httpx

        try:
            r = httpx.get(
                f"{self.server_url}/api/runs/{run_id}/channels",
                params={"format": "csv"},
                headers={"Authorization": f"Bearer {self.server_token}"} if self.server_token else None,
                timeout=30,
            )
            if r.status_code != 200:
                self._set_status(f"replay of run {run_id}: the server answered {r.status_code}")
                return
            ch = parse_run_channels_csv(r.text)
            t = ch["t"]
            ref = np.column_stack([ch["ref_x_front"], ch["ref_x_rear"]])
            x = np.column_stack([ch["x_front"], ch["x_rear"]])
        except (httpx.HTTPError, KeyError, ValueError, StopIteration) as exc:
            self._set_status(f"replay of run {run_id} failed: {exc}")
            return
        mid = float(ref[0].mean())
        wall0 = time.monotonic()
        duration = float(t[-1] - t[0]) if t.size else 0.0
        while not self._stop.is_set() and not self._live_active():
            now = time.monotonic() - wall0
            k = int(np.searchsorted(t, t[0] + now))
            if k >= t.size:
                break
            lo = max(0, k - 2000)
            e = x[lo : k + 1] - ref[lo : k + 1]
            self._publish_replay(
                {
                    "run_id": run_id,
                    "rig_name": "replay",
                    "replay": True,
                    "mid_stroke_m": mid,
                    "wheelbase_m": 1.145,
                    "fraction": now / duration if duration > 0 else 1.0,
                    "elapsed_s": now,
                    "eta_s": max(duration - now, 0.0),
                    "metrics": {
                        "front": {"rmse_m": float(np.sqrt(np.mean(e[:, 0] ** 2)))},
                        "rear": {"rmse_m": float(np.sqrt(np.mean(e[:, 1] ** 2)))},
                        "trip": None,
                        "simulated_s": float(t[k] - t[0]),
                    },
                    "window": {"t_s": t[lo : k + 1], "ref_x_m": ref[lo : k + 1], "x_m": x[lo : k + 1]},
                }
            )
            time.sleep(1.0 / self.max_rate_hz)

    def _publish_replay(self, snapshot: dict[str, Any]) -> None:
        with self._lock:
            self._slot = snapshot
        self._wake.set()

    def _live_active(self) -> bool:
        return self._last_live is not None and time.monotonic() - self._last_live < IDLE_AFTER_S

    def _set_status(self, text: str) -> None:
        with contextlib.suppress(Exception):
            self.handles.status.content = text

    def _render_loop(self) -> None:
        try:
            while not self._stop.is_set():
                self._wake.wait(timeout=0.5)
                self._wake.clear()
                with self._lock:
                    snap, self._slot = self._slot, None
                if snap is not None:
                    self._render(snap)
                    self._last_any = time.monotonic()
                    self._idle = False
                    self.frames_rendered += 1
                elif not self._idle and (
                    self._last_any is None or time.monotonic() - self._last_any > IDLE_AFTER_S
                ):
                    self._clear()
                    self._idle = True
                self._stop.wait(1.0 / self.max_rate_hz)
        except BaseException as exc:  # reported to the worker, which stops (failed side task)
            self._failure = exc
            log.error("live view failed: %s", exc)

    def _clear(self) -> None:
        """Back to idle after a run: abort hidden, rig at mid-stroke, plots and colours cleared."""
        h = self.handles
        self._reset_plots()  # first: once the abort button is hidden, the plots are the idle ones
        self._plots_for = None
        with self.server.atomic():
            h.abort.visible = False
            h.progress.value = 0.0
            h.status.content = "**idle**: waiting for a run (the last one has ended)"
            for i, x_pos in enumerate((0.5725, -0.5725)):
                self._place_actuator(i, x_pos, 0.0, 0.0, (120, 125, 135))
            self._place_bike(0.5725, 0.0, 0.0)

    def _place_actuator(
        self, i: int, x_pos: float, shown: float, ref_shown: float, colour: tuple[int, int, int]
    ) -> None:
        h = self.handles
        h.pans[i].position = (x_pos, 0.0, PAN_TOP_M + shown - 0.0175)
        h.pans[i].color = colour
        h.actuator_rods[i].position = (x_pos, 0.0, PAN_TOP_M + shown - 0.17)
        h.ref_markers[i].position = (x_pos, 0.0, PAN_TOP_M + ref_shown)
        h.wheels[i].position = (x_pos, 0.0, PAN_TOP_M + shown + WHEEL_RADIUS_M)

    def _place_bike(self, half: float, front: float, rear: float) -> None:
        """Body heave and pitch from the two (exaggerated) wheel heights."""
        h = self.handles
        hub_f = np.array([half, 0.0, PAN_TOP_M + front + WHEEL_RADIUS_M])
        hub_r = np.array([-half, 0.0, PAN_TOP_M + rear + WHEEL_RADIUS_M])
        pitch = math.atan2(front - rear, 2.0 * half)
        centre = 0.5 * (hub_f + hub_r)
        q = pitch_quaternion(-pitch)
        along = np.array([math.cos(pitch), 0.0, math.sin(pitch)])
        up = np.array([-math.sin(pitch), 0.0, math.cos(pitch)])
        body = centre + BODY_ABOVE_HUB_M * up
        h.body.position = tuple(body)
        h.body.wxyz = q
        h.tank.position = tuple(body + 0.15 * along + 0.11 * up)
        h.tank.wxyz = q
        h.seat.position = tuple(body - 0.25 * along + 0.13 * up)
        h.seat.wxyz = q
        head = body + 0.36 * along + 0.2 * up  # steering head
        pivot = body - 0.2 * along - 0.05 * up  # swing-arm pivot
        h.bike.points = np.array([[hub_f, head], [hub_r, pivot], [head, head + 0.12 * up]], dtype=np.float32)

    def _render(self, snap: dict[str, Any]) -> None:
        w = snap["window"]
        h = self.handles
        if w["t_s"].shape[0] == 0:
            return
        mid = snap["mid_stroke_m"]
        half = snap["wheelbase_m"] / 2.0
        x_now = w["x_m"][-1] - mid  # displacement about mid-stroke [m]
        ref_now = w["ref_x_m"][-1] - mid
        k = MOTION_EXAGGERATION
        trip = snap["metrics"].get("trip")
        replay = bool(snap.get("replay"))
        run_key = (snap["run_id"], replay)
        if self._plots_for != run_key:  # a new run (or replay): x-range from scratch
            self._reset_plots()
            self._plots_for = run_key
        with self.server.atomic():
            for i, x_pos in enumerate((half, -half)):
                colour = error_colour(float(x_now[i] - ref_now[i]))
                self._place_actuator(i, x_pos, k * float(x_now[i]), k * float(ref_now[i]), colour)
            self._place_bike(half, k * float(x_now[0]), k * float(x_now[1]))
            h.abort.visible = not replay  # abort only while a run is in flight
            h.progress.value = float(100.0 * min(max(snap["fraction"], 0.0), 1.0))
            m = snap["metrics"]
            eta = snap["eta_s"]
            what = (
                f"**replay of run {snap['run_id']}**"
                if replay
                else f"**run {snap['run_id']}** on `{snap['rig_name']}`"
            )
            e_now = 1e3 * np.abs(x_now - ref_now)
            h.status.content = (
                f"{what}: {100 * snap['fraction']:.1f} %, t = {m.get('simulated_s', 0.0):.2f} s, "
                f"elapsed {snap['elapsed_s']:.1f} s"
                + (f", {eta:.1f} s left" if eta is not None else "")
                + f"  \nRMSE front {1e3 * m['front']['rmse_m']:.3f} mm, rear {1e3 * m['rear']['rmse_m']:.3f} mm; "
                f"error now {e_now[0]:.2f} / {e_now[1]:.2f} mm"
                + f"  \nmotion drawn x{k:g}"
                + (f"  \n**TRIP: {trip}**" if trip else "")
            )
            for i in range(2):
                y = np.stack([w["ref_x_m"][:, i] - mid, w["x_m"][:, i] - mid], axis=1) * 1e3
                t, yd = decimate(w["t_s"], y)
                h.plots[i].data = (t, yd[:, 0], yd[:, 1])
