"""Browser viewer (viser 1.1): bodies, lines coloured by tension, trails, playback, tension plot.

``serve(outdir, host, port)`` starts the server and returns a :class:`ViewerApp` with
``.url`` and ``.stop()``; ``posttraj view`` calls it. ``export_viser(outdir, path)`` writes a
``.viser`` recording that viser's bundled client plays from any static web server.

Everything is drawn under ``/world``; when "follow" is on the world node is moved by minus
the system centroid, so the vehicle stays at the origin of the view (this also works in a
``.viser`` playback, where no Python runs). Geometry comes from :mod:`viewer.scene`.
"""

from __future__ import annotations

import shutil
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from viewer import scene as sc
from viewer import shapes
from viewer.source import WORST, OutputFolder, load_run, open_folder

SPEEDS = ("0.1x", "0.25x", "0.5x", "1x", "2x", "5x", "10x")
CANOPY_RGB = (235, 120, 40)
CAPSULE_RGB = (200, 205, 215)
TRAIL_RGB = {"canopy": (255, 150, 60), "capsule": (80, 160, 255), "point": (120, 220, 120)}
LINE_PLOT_COLOURS = ("#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf")
CAMERA_OFFSET = np.array([19.0, -24.0, 7.0])  # [m] from the system centroid
FPS = 30.0
MIN_FAR = 1000.0  # [m] viser's default far clipping plane


def payload_body(meta: dict) -> str:
    """The body a Monte Carlo cloud follows: the heaviest one (the payload under the
    canopies), whatever the deck calls it; the last body when no masses are recorded."""
    bodies = meta.get("bodies", [])
    if not bodies:
        raise ValueError("the run's metadata lists no bodies")
    return max(reversed(bodies), key=lambda b: float(b.get("mass") or 0.0))["name"]


def camera_far(points: np.ndarray) -> float:
    """Far clipping plane [m] that keeps everything in ``points`` (N, 3) visible.

    viser's camera clips at 1 km by default, but a real descent is kilometres long: with
    follow off (or an overview camera) the bodies and the Monte Carlo cloud then lie
    beyond the far plane and the 3D view is empty. Four bounding-box diagonals leave room
    to orbit and zoom out.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) == 0:
        return MIN_FAR
    diag = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    return max(MIN_FAR, 4.0 * diag + 4.0 * float(np.linalg.norm(CAMERA_OFFSET)))


def _rgb_segments(rgb: np.ndarray) -> np.ndarray:
    """(n, 3) per-segment colours -> (n, 2, 3) per-vertex colours."""
    return np.repeat(np.asarray(rgb, dtype=np.uint8)[:, None, :], 2, axis=1)


class SceneDrawing:
    """Viser nodes for one :class:`~viewer.scene.Scene` under ``/world``; ``update(i)`` poses them."""

    def __init__(self, scene_api, scene: sc.Scene, follow: bool = True):
        self.api = scene_api
        self.scene = scene
        self.follow = follow
        self.show_trails = True
        self.index = 0
        self._handles: dict[str, Any] = {}  # viser scene handles
        self._statics: list[Any] = []
        self._cloud_tracks: list[tuple[np.ndarray, np.ndarray]] = []

    # ---------------------------------------------------------------- building
    def draw(self) -> None:
        """Add every node for the scene (call once per run, then :meth:`update`)."""
        api, s = self.api, self.scene
        if "world" not in self._handles:
            self._handles["world"] = api.add_frame("/world", show_axes=False)

        def keep(handle, key: str | None = None):
            self._statics.append(handle)
            if key:
                self._handles[key] = handle
            return handle

        z0 = float(min(b.position[0, 2] for b in s.bodies)) - 15.0
        keep(
            api.add_grid(
                "/world/grid",
                width=400.0,
                height=400.0,
                cell_size=10.0,
                section_size=50.0,
                position=(0.0, 0.0, z0),
            )
        )
        for b in s.bodies:
            root = f"/world/bodies/{b.name}"
            keep(
                api.add_frame(root, show_axes=True, axes_length=1.5, axes_radius=0.04),
                f"body:{b.name}",
            )
            if b.shape == "canopy":
                mesh, susp = shapes.canopy_geometry(b.sref, b.attach_B)
                keep(
                    api.add_mesh_simple(
                        f"{root}/canopy", mesh.vertices, mesh.faces, color=CANOPY_RGB, side="double"
                    )
                )
                if len(susp):
                    keep(
                        api.add_line_segments(
                            f"{root}/suspension",
                            susp,
                            colors=(110, 110, 110),
                            thickness=1.0,
                            thickness_units="screen",
                        )
                    )
            elif b.shape == "capsule":
                mesh = shapes.capsule_mesh(b.sref, b.attach_B)
                keep(
                    api.add_mesh_simple(
                        f"{root}/capsule",
                        mesh.vertices,
                        mesh.faces,
                        color=CAPSULE_RGB,
                        flat_shading=True,
                    )
                )
            else:
                keep(api.add_icosphere(f"{root}/point", radius=0.4, color=CAPSULE_RGB))
            for name, p in b.attach_B.items():
                keep(
                    api.add_icosphere(
                        f"{root}/attach_{name}",
                        radius=0.06,
                        color=(30, 30, 30),
                        position=tuple(float(v) for v in p),
                    )
                )
            keep(
                api.add_line_segments(
                    f"/world/path/{b.name}",
                    sc.polyline_segments(s.trail(b.name)),
                    colors=(185, 185, 185),
                    thickness=1.0,
                    thickness_units="screen",
                )
            )
            start = np.repeat(s.body(b.name).position[:1], 2, axis=0)
            keep(
                api.add_line_segments(
                    f"/world/trail/{b.name}",
                    sc.polyline_segments(start),
                    colors=TRAIL_RGB.get(b.shape, (255, 0, 255)),
                    thickness=3.0,
                    thickness_units="screen",
                ),
                f"trail:{b.name}",
            )
        if s.lines:
            keep(
                api.add_line_segments(
                    "/world/lines",
                    s.segments(0),
                    colors=_rgb_segments(s.segment_rgb(0)),
                    thickness=4.0,
                    thickness_units="screen",
                ),
                "lines",
            )
        for name in s.confluences:
            keep(
                api.add_icosphere(f"/world/confluence/{name}", radius=0.12, color=(20, 20, 20)),
                f"conf:{name}",
            )
        self.update(0)

    def add_cloud(
        self,
        trails: list[np.ndarray],
        finals: np.ndarray,
        rgb: np.ndarray,
        times: list[np.ndarray] | None = None,
    ) -> None:
        """All runs' lander trails (list of (P, 3)) and final points, coloured per run.

        With ``times`` (one (P,) array per trail [s]) every run's position at the current
        time is drawn too (``cloud_now``, moved by :meth:`update`).
        """
        segs, cols = [], []
        for tr, c in zip(trails, rgb, strict=False):
            sg = sc.polyline_segments(tr)
            segs.append(sg)
            cols.append(np.broadcast_to(np.asarray(c, np.uint8), sg.shape).copy())
        if segs:
            self._handles["cloud_trails"] = self.api.add_line_segments(
                "/world/cloud/trails",
                np.concatenate(segs),
                colors=np.concatenate(cols),
                thickness=1.5,
                thickness_units="screen",
            )
        self._handles["cloud_final"] = self.api.add_point_cloud(
            "/world/cloud/final",
            points=np.asarray(finals, np.float32),
            colors=np.asarray(rgb, np.uint8),
            point_size=0.8,
            precision="float32",
        )
        if times is not None:
            self._cloud_tracks = [
                (np.asarray(t, np.float64), np.asarray(tr, np.float64))
                for t, tr in zip(times, trails, strict=False)
            ]
            self._handles["cloud_now"] = self.api.add_point_cloud(
                "/world/cloud/now",
                points=self.cloud_now(),
                colors=np.asarray(rgb, np.uint8),
                point_size=1.5,
                precision="float32",
            )

    def cloud_now(self, t: float | None = None) -> np.ndarray | None:
        """(R, 3) float32 position of every run's lander at time ``t`` [s] (default: the
        current row; a run that ended earlier stays at its last point), None without a cloud."""
        if not self._cloud_tracks:
            return None
        t = float(self.scene.time[self.index]) if t is None else float(t)
        return np.array(
            [[np.interp(t, tt, tr[:, k]) for k in range(3)] for tt, tr in self._cloud_tracks],
            dtype=np.float32,
        )

    def set_cloud_visible(self, visible: bool) -> None:
        for key in ("cloud_trails", "cloud_final", "cloud_now"):
            if key in self._handles:
                self._handles[key].visible = visible

    def remove_run(self) -> None:
        """Remove this run's nodes but keep the world node and a cloud (for switching runs)."""
        for h in reversed(self._statics):
            try:
                h.remove()
            except Exception:  # already gone with its parent
                pass
        self._statics.clear()
        for k in [k for k in self._handles if not k.startswith("cloud") and k != "world"]:
            self._handles.pop(k)

    # ---------------------------------------------------------------- per frame
    def update(self, i: int) -> None:
        """Pose every node at output row ``i``."""
        s = self.scene
        i = int(min(max(i, 0), len(s.time) - 1))
        self.index = i
        centre = s.centroid(i)
        self._handles["world"].position = tuple(-centre) if self.follow else (0.0, 0.0, 0.0)
        for b in s.bodies:
            h = self._handles[f"body:{b.name}"]
            h.position = tuple(float(v) for v in b.position[i])
            h.wxyz = tuple(float(v) for v in b.wxyz[i])
            tr = self._handles[f"trail:{b.name}"]
            tr.visible = self.show_trails
            if not self.show_trails:
                continue
            pts = s.trail(b.name, i, max_points=600)
            if len(pts) < 2:
                pts = np.repeat(pts, 2, axis=0)
            tr.points = sc.polyline_segments(pts).astype(np.float32)
        if "lines" in self._handles:
            h = self._handles["lines"]
            h.points = s.segments(i)
            h.colors = _rgb_segments(s.segment_rgb(i))
        for name, pos in s.confluences.items():
            self._handles[f"conf:{name}"].position = tuple(float(v) for v in pos[i])
        if "cloud_now" in self._handles:
            self._handles["cloud_now"].points = self.cloud_now()


def _force_text(force: float) -> str:
    return f"{force:.3g} N" if abs(force) < 1000.0 else f"{force / 1000:.2f} kN"


def _tension_plot_data(scene: sc.Scene, i: int, max_points: int = 1500):
    """uPlot data: time, one series per line [kN], and a spike marking row ``i``.

    Min/max decimated (:mod:`posttraj.io.decimate`): every line's largest tension is drawn,
    however many rows the run has (a stride would skip a snatch peak between kept rows).
    """
    from posttraj.io.decimate import minmax_decimate

    if not scene.lines:
        return (scene.time[:1], np.zeros(1))
    t, ys = minmax_decimate(scene.time, [ln.tension / 1000.0 for ln in scene.lines], max_points)
    top = max([float(np.max(y)) for y in ys] + [1e-3]) * 1.05
    j = int(np.argmin(np.abs(t - scene.time[i])))
    marker = np.zeros_like(t)
    marker[j] = top
    return (t, *ys, marker)


class ViewerApp:
    """A running viewer: the viser server, the GUI, the drawing and the playback thread."""

    def __init__(
        self,
        server,
        folder: OutputFolder,
        requested_port: int | None = None,
        clock=time.monotonic,
    ):
        self.server = server
        self._clock = clock  # wall clock [s] driving playback (tests inject a manual one)
        self.folder = folder
        self.requested_port = requested_port
        self.run_id: int | None = None
        self._drawing: SceneDrawing | None = None
        self._frame: sc.LocalFrame | None = None
        self._time = 0.0
        self._playing = False
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_plot = 0.0
        self.gui: dict[str, Any] = {}  # viser GUI handles
        self.quiet = False
        self.camera_far = MIN_FAR

    # ---------------------------------------------------------------- properties
    @property
    def host(self) -> str:
        return self.server.get_host()

    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def url(self) -> str:
        host = self.host
        host = {"0.0.0.0": "127.0.0.1", "": "127.0.0.1", "::": "::1"}.get(host, host)
        host = f"[{host}]" if ":" in host else host
        return f"http://{host}:{self.port}/"

    @property
    def drawing(self) -> SceneDrawing:
        """The scene drawing of the loaded run (after :meth:`build`)."""
        if self._drawing is None:
            raise RuntimeError("ViewerApp.build() has not loaded a run yet")
        return self._drawing

    @property
    def frame(self) -> sc.LocalFrame:
        """The local scene frame of the loaded run (after :meth:`build`)."""
        if self._frame is None:
            raise RuntimeError("ViewerApp.build() has not loaded a run yet")
        return self._frame

    @property
    def scene(self) -> sc.Scene:
        return self.drawing.scene

    @property
    def time(self) -> float:
        return self._time

    @property
    def playing(self) -> bool:
        return self._playing

    def body_position(self, name: str) -> np.ndarray:
        """Current scene position [m] of a body CG (before the follow offset)."""
        return self.scene.body(name).position[self.drawing.index].astype(np.float64)

    # ---------------------------------------------------------------- setup
    def build(self, run: str | int | None = None) -> ViewerApp:
        """Load the chosen run, draw it and add the GUI."""
        srv = self.server
        srv.scene.set_up_direction("+z")
        srv.scene.add_light_hemisphere(
            "/light/sky", sky_color=(255, 255, 255), ground_color=(80, 80, 80), intensity=1.5
        )
        srv.scene.add_light_directional(
            "/light/sun", color=(255, 255, 255), intensity=1.5, wxyz=(0.92, 0.2, 0.3, 0.0)
        )
        srv.initial_camera.position = tuple(CAMERA_OFFSET)
        srv.initial_camera.look_at = (0.0, 0.0, 0.0)
        srv.initial_camera.up = (0.0, 0.0, 1.0)
        run_id = self.folder.resolve_run(run)
        df, meta = load_run(self.folder, run_id)
        self._frame = sc.LocalFrame.at(sc.reference_point_N(df, meta))
        self._meta = meta
        self._add_gui(sc.build_scene(df, meta, self.frame))
        self._show_run(run_id, df, meta)
        if self.folder.is_montecarlo:
            self._draw_cloud()
        self.camera_far = camera_far(self._extent_points())
        srv.initial_camera.far = self.camera_far
        return self

    def _extent_points(self) -> np.ndarray:
        """Every body CG of the shown run and every cloud trail point (scene frame)."""
        pts = [b.position for b in self.scene.bodies]
        pts += [tr for _, tr in self.drawing._cloud_tracks]
        return np.concatenate(pts).astype(np.float64)

    def _add_gui(self, first: sc.Scene) -> None:
        import viser

        gui = self.server.gui
        title = self.folder.path.name
        gui.configure_theme(control_width="large", dark_mode=False, show_share_button=False)
        self.gui["info"] = gui.add_markdown(f"**{title}**")
        if self.folder.is_montecarlo:
            self.gui["run"] = gui.add_dropdown("run", self._run_options(), initial_value=WORST)
            self.gui["run"].on_update(lambda e: self.select_run(e.target.value))
            self.gui["cloud"] = gui.add_checkbox("all runs cloud", initial_value=True)
            self.gui["cloud"].on_update(lambda e: self.drawing.set_cloud_visible(e.target.value))
        dt = float(np.min(np.diff(first.time))) if len(first.time) > 1 else 0.01
        self.gui["time"] = gui.add_slider(
            "time [s]",
            min=float(first.time[0]),
            max=float(first.time[-1]),
            step=max(dt, 1e-4),
            initial_value=float(first.time[0]),
        )
        self.gui["time"].on_update(lambda e: self._on_slider(float(e.target.value)))
        self.gui["play"] = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
        self.gui["play"].on_click(lambda _: self.toggle())
        self.gui["speed"] = gui.add_dropdown("playback speed", SPEEDS, initial_value="1x")
        self.gui["loop"] = gui.add_checkbox("loop", initial_value=False)
        self.gui["follow"] = gui.add_checkbox("follow system", initial_value=True)
        self.gui["follow"].on_update(lambda e: self._set_follow(bool(e.target.value)))
        self.gui["trails"] = gui.add_checkbox("trails", initial_value=True)
        self.gui["trails"].on_update(lambda e: self._set_trails(bool(e.target.value)))
        self.gui["plot"] = gui.add_uplot(
            _tension_plot_data(first, 0),
            self._plot_series(first),
            title="line tension [kN]",
            scales={"x": {"time": False, "auto": True}, "y": {"auto": True}},
            aspect=1.6,
        )
        self.gui["readout"] = gui.add_markdown("")

    def _plot_series(self, s: sc.Scene):
        series: list[dict[str, Any]] = [{"label": "t [s]"}]
        for k, ln in enumerate(s.lines):
            series.append(
                {
                    "label": ln.name,
                    "stroke": LINE_PLOT_COLOURS[k % len(LINE_PLOT_COLOURS)],
                    "width": 1.5,
                }
            )
        series.append({"label": "now", "stroke": "#000000", "width": 1.0, "dash": (4, 4)})
        return tuple(series)

    def _run_options(self) -> tuple[str, ...]:
        return (WORST,) + tuple(self._run_label(r) for r in self.folder.run_ids)

    def _run_label(self, rid: int) -> str:
        peak = self.folder.peak_tension(rid)
        peak_txt = f", peak {peak / 1000:.1f} kN" if peak is not None else ""
        return f"run {rid} ({self.folder.status(rid) or '?'}{peak_txt})"

    def _draw_cloud(self, max_runs: int = 2000) -> None:
        """Every run's lander path and final point, coloured by the run's peak tension."""

        body = payload_body(self._meta)
        cols = [f"{body}.r_BN_N[{k}]" for k in range(3)]
        trails, times, finals, peaks = [], [], [], []
        for rid, df in self.folder.iter_runs(["time", *cols], max_runs):
            r = self.frame.to_scene(df[cols].to_numpy(np.float64))
            t = df["time"].to_numpy(np.float64)
            step = max(1, len(r) // 300)
            trails.append(np.concatenate([r[::step], r[-1:]]))
            times.append(np.concatenate([t[::step], t[-1:]]))
            finals.append(r[-1])
            peak = self.folder.peak_tension(rid)
            peaks.append(np.nan if peak is None else peak)
        peaks = np.nan_to_num(np.asarray(peaks), nan=0.0)
        span = float(peaks.max() - peaks.min()) or 1.0  # colour by rank in the campaign
        rgb = sc.tension_rgb(peaks - peaks.min() + 1e-9 * span, np.ones(len(peaks), bool), span)
        self.drawing.add_cloud(trails, np.asarray(finals), rgb, times=times)

    def _show_run(self, run_id, df, meta) -> None:
        with self._lock:
            s = sc.build_scene(df, meta, self.frame)
            follow = self.gui["follow"].value if "follow" in self.gui else True
            if self._drawing is None:
                self._drawing = SceneDrawing(self.server.scene, s, follow=follow)
            else:
                self.drawing.remove_run()
                self.drawing.scene = s
            self.drawing.show_trails = self.gui["trails"].value if "trails" in self.gui else True
            self.run_id = run_id
            self.drawing.draw()
            sl = self.gui["time"]
            sl.min, sl.max = float(s.time[0]), float(s.time[-1])
            self.gui["plot"].series = self._plot_series(s)
            label = "" if run_id is None else f" · {self._run_label(run_id)}"
            self.gui["info"].content = f"**{self.folder.path.name}**{label}"
            self._time = min(max(self._time, float(s.time[0])), float(s.time[-1]))
            self._render(force_plot=True)

    # ---------------------------------------------------------------- interaction
    def select_run(self, choice: str | int) -> None:
        """Switch the shown run: WORST, a run id, or a dropdown label ``run <id> (...)``."""
        if isinstance(choice, str) and choice.startswith("run "):
            choice = int(choice.split()[1])
        rid = self.folder.resolve_run(choice)
        if rid == self.run_id:
            return
        df, meta = load_run(self.folder, rid)
        self._show_run(rid, df, meta)

    def set_time(self, t: float) -> None:
        """Show time ``t`` [s] (clamped to the run)."""
        s = self.scene
        self._time = float(min(max(t, s.time[0]), s.time[-1]))
        self.gui["time"].value = self._time  # calls _on_slider when it changes
        self._render()

    def _on_slider(self, t: float) -> None:
        self._time = t
        self._render()

    def play(self) -> None:
        if self._time >= self.scene.time[-1]:
            self.set_time(float(self.scene.time[0]))
        self._playing = True
        self.gui["play"].label = "Pause"
        self.gui["play"].icon = _icon("PLAYER_PAUSE")

    def pause(self) -> None:
        with self._lock:  # waits for a frame in progress (see advance)
            self._playing = False
            self.gui["play"].label = "Play"
            self.gui["play"].icon = _icon("PLAYER_PLAY")

    def toggle(self) -> None:
        self.pause() if self._playing else self.play()

    def _set_follow(self, on: bool) -> None:
        self.drawing.follow = on
        self._render()

    def _set_trails(self, on: bool) -> None:
        self.drawing.show_trails = on
        self._render()

    def _render(self, force_plot: bool = False) -> None:
        with self._lock, self.server.atomic():
            s = self.scene
            i = s.index_at(self._time)
            self.drawing.update(i)
            now = time.monotonic()
            if force_plot or now - self._last_plot > 0.2 or not self._playing:
                self.gui["plot"].data = _tension_plot_data(s, i)
                self._last_plot = now
            ten = ", ".join(
                f"{ln.name} {_force_text(ln.tension[i])}"
                if ln.taut[i] and ln.tension[i] > 0
                else f"{ln.name} slack"
                for ln in s.lines
            )
            alpha = sc.alpha_text(s, i)
            self.gui["readout"].content = f"t = {s.time[i]:.3f} s · phase {s.phase[i]}  \n{ten}" + (
                f"  \n{alpha}" if alpha else ""
            )

    def _loop(self) -> None:
        last = self._clock()
        while not self._stop.wait(1.0 / FPS):
            now = self._clock()
            wall_dt, last = now - last, now
            if self._playing:
                self.advance(wall_dt)

    def advance(self, wall_dt: float) -> None:
        """Advance playback by ``wall_dt`` seconds of wall time at the chosen speed (the
        playback thread calls this every frame; it stops at the end unless looping).

        Runs under the viewer's lock, as :meth:`pause` does, so that once ``pause()``
        returns no frame is half applied (time, slider and bodies agree)."""
        with self._lock:
            if not self._playing:
                return
            speed = float(self.gui["speed"].value.rstrip("x"))
            t_end = float(self.scene.time[-1])
            t = self._time + wall_dt * speed
            stop = False
            if t >= t_end:
                if self.gui["loop"].value:
                    t = float(self.scene.time[0])
                else:
                    t, stop = t_end, True
            try:
                self.set_time(t)
            except Exception:  # a run switch in progress; try again next tick
                return
            if stop:  # after the time is set: a reader seeing "paused" sees the end
                self.pause()

    def start(self) -> ViewerApp:
        self._thread = threading.Thread(target=self._loop, name="posttraj-playback", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop playback and the server (joins the threads)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        with _quiet(self.quiet):
            self.server.stop()


def _icon(name: str):
    import viser

    return getattr(viser.Icon, name)


def serve(
    outdir,
    host: str = "127.0.0.1",
    port: int = 8080,
    run: str | int | None = None,
    verbose: bool = False,
    clock=time.monotonic,
) -> ViewerApp:
    """Start the viewer on ``host:port`` (the next free port if busy; 0 = any) and return it.

    ``run`` picks the Monte Carlo run shown first: a run id, or None / ``"worst peak
    tension"`` for the run with the largest line tension. ``clock`` is the wall clock that
    drives playback [s]. Raises ``OSError`` at once if ``host`` is not an address of this
    machine (viser itself would retry port after port). The websocket refuses a browser
    page served from another origin (cross-site websocket hijacking), and a connection that
    never completes a websocket handshake (a port probe) logs one line, not a traceback.
    """
    import viser

    check_bindable(host)
    folder = open_folder(outdir)
    with _quiet(not verbose), _guarded_websocket_serve():
        server = viser.ViserServer(host=host, port=port, verbose=verbose)
    try:
        app = ViewerApp(server, folder, requested_port=port, clock=clock).build(run)
    except BaseException:
        with _quiet(True):
            server.stop()
        raise
    app.quiet = not verbose
    return app.start()


def check_bindable(host: str) -> None:
    """Raise ``OSError`` (with the reason) unless a TCP socket can be bound on ``host``."""
    import socket

    try:
        infos = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise OSError(f"cannot resolve host {host!r}: {exc.strerror}") from exc
    family, _, _, _, addr = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as s:
        try:
            s.bind(addr[:2] if family == socket.AF_INET else addr)
        except OSError as exc:
            raise OSError(f"{host} is not an address of this machine ({exc.strerror})") from exc


def same_origin(origin: str | None, host_header: str | None) -> bool:
    """True when a websocket request may proceed: no ``Origin`` (not a browser page) or an
    ``Origin`` whose ``host:port`` is the ``Host`` the request was sent to."""
    from urllib.parse import urlsplit

    if origin is None:
        return True
    if not host_header:
        return False
    try:
        netloc = urlsplit(origin).netloc
    except ValueError:
        return False
    return netloc.lower() == host_header.lower()


_SERVE_PATCH = threading.Lock()


class _OneLineHandshakeErrors:
    """A logging filter for ``websockets.server``: a failed opening handshake (a port
    probe, a plain HTTP client going away) becomes one WARNING line without a traceback."""

    def filter(self, record) -> bool:
        if record.getMessage() == "opening handshake failed":
            exc = record.exc_info[1] if record.exc_info else None
            cause = exc.__cause__ if exc is not None and exc.__cause__ else exc
            record.msg = "posttraj viewer: connection closed before a websocket handshake (%s)"
            record.args = (type(cause).__name__ if cause is not None else "no request",)
            record.exc_info = None
            record.exc_text = None
            record.levelname = "WARNING"
        return True


def _guarded_websocket_serve():
    """While viser starts its server, wrap ``websockets.asyncio.server.serve`` so that its
    ``process_request`` refuses cross-origin websocket upgrades (HTTP 403) and its logger
    reports failed handshakes on one line. viser has no hook for either; the patch is
    process-wide only for the moment viser calls ``serve`` (under a lock) and is removed
    before this returns."""
    import contextlib
    import logging

    import websockets.asyncio.server as ws_server

    log = logging.getLogger("websockets.server")
    if not any(isinstance(f, _OneLineHandshakeErrors) for f in log.filters):
        log.addFilter(_OneLineHandshakeErrors())

    @contextlib.contextmanager
    def patched():
        original = ws_server.serve

        def serve(*args, process_request=None, **kw):
            def guard(connection, request):
                headers = request.headers
                if headers.get("Upgrade", "").lower() == "websocket" and not same_origin(
                    headers.get("Origin"), headers.get("Host")
                ):
                    return connection.respond(403, "cross-origin websocket refused\n")
                return process_request(connection, request) if process_request else None

            return original(*args, process_request=guard, **kw)

        with _SERVE_PATCH:
            ws_server.serve = serve
            try:
                yield
            finally:
                ws_server.serve = original

    return patched()


def _quiet(on: bool):
    """Silence viser's banner and "Server stopped" line (it prints them unconditionally)."""
    import contextlib
    import io

    return contextlib.redirect_stdout(io.StringIO()) if on else contextlib.nullcontext()


def export_viser(
    outdir, path, run: str | int | None = None, fps: float = 20.0, max_seconds: float = 600.0
) -> Path:
    """Write a ``.viser`` playback of one run to ``path`` and viser's client next to it.

    The recording advances in simulation time (1 s of playback = 1 s simulated), sampled at
    ``fps`` frames per second, for at most ``max_seconds``. ``index.html`` (the bundled viser
    client) is copied into the same folder unless one is already there, so serving that
    folder with any static server and opening ``index.html?playbackPath=<name>.viser``
    plays it.
    """
    import viser

    path = Path(path)
    folder = open_folder(outdir)
    run_id = folder.resolve_run(run)
    df, meta = load_run(folder, run_id)
    s = sc.build_scene(df, meta)
    with _quiet(True):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        server.scene.set_up_direction("+z")
        server.scene.add_light_hemisphere(
            "/light/sky", sky_color=(255, 255, 255), ground_color=(80, 80, 80), intensity=1.5
        )
        server.scene.add_light_directional(
            "/light/sun", color=(255, 255, 255), intensity=1.5, wxyz=(0.92, 0.2, 0.3, 0.0)
        )
        server.initial_camera.position = tuple(CAMERA_OFFSET)
        server.initial_camera.look_at = (0.0, 0.0, 0.0)
        server.initial_camera.far = camera_far(np.concatenate([b.position for b in s.bodies]))
        drawing = SceneDrawing(server.scene, s, follow=True)
        drawing.show_trails = False  # the whole path is drawn; per-frame trails bloat the file
        serializer = server.get_scene_serializer()
        drawing.draw()
        t0, t1 = float(s.time[0]), float(s.time[-1])
        n = int(min((t1 - t0), max_seconds) * fps) + 1
        for k, t in enumerate(np.linspace(t0, min(t1, t0 + max_seconds), max(n, 2))):
            if k:
                serializer.insert_sleep(1.0 / fps)
            drawing.update(s.index_at(t))
        data = serializer.serialize()
    finally:
        with _quiet(True):
            server.stop()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    index = path.parent / "index.html"
    if not index.exists():
        shutil.copyfile(client_index_html(), index)
    return path


def client_index_html() -> Path:
    """Path of the viser client bundled in the viser wheel (one self-contained file)."""
    import viser

    return Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"
