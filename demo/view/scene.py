"""The browser page of a request: a viser scene and its panel, drawn from a timeline.

:class:`ViewerPage` builds, on a ``viser.ViserServer``, the table and blocks (the
catalogue's colours and shapes), the Panda from pybullet_data's URDF (through
``viser.extras.ViserUrdf``, which loads it with yourdfpy), the person's head with its
facing ray, both finger rays while pointing, the fixation marks, the planned path of
the guess being shown (the previews' cyan line), a belief bar beside each block, and
the speech hypothesis as a subtitle.  The panel holds the time slider (attempts,
answers and exclusions marked), a play button, the top beliefs and their plot over
request time.  :meth:`ViewerPage.show` draws request time t; every drawing goes through
it, under one lock, so the slider's callback, the player thread and the live view's
thread never interleave.
"""
from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np
import trimesh
import pybullet_data
import viser
import yourdfpy
from viser import uplot
from viser.extras import ViserUrdf

from demo.view.timeline import HANDS, RequestTimeline, ray_end
from planner import panda
from robot_assets import catalog

URDF_DIR = Path(pybullet_data.getDataPath()) / Path(panda.URDF).parent
TABLE_RGB = (184, 143, 97)  # robot_assets/table.urdf's "wood"
CYAN = (0, 220, 255)  # the previews' planned path
HEAD_RGB = (240, 200, 170)
HAND_RGB = {"left": (255, 140, 0), "right": (200, 0, 200)}
FIXATION_RGB = (255, 255, 255)
BAR_HEIGHT_M = 0.15  # a belief of 1 stands this tall beside its block
PLAY_DT_S = 0.05  # the player's step (request seconds per step at speed 1)
TOP_N = 5
SERIES_RGB = ("#e41a1c", "#377eb8", "#4daf4a", "#984ea3", "#ff7f00")


def rgb(colour: str) -> tuple[int, int, int]:
    """A catalogue colour as 0-255 RGB."""
    r, g, b, _a = catalog.RGBA[colour]
    return int(round(255 * r)), int(round(255 * g)), int(round(255 * b))


def yaw_wxyz(yaw: float) -> tuple[float, float, float, float]:
    return math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)


def load_panda_urdf(textures: bool = False) -> yourdfpy.URDF:
    """pybullet_data's panda.urdf with its meshes (``package://`` resolved beside the file),
    their textures turned into vertex colours (``textures=True``: kept, as the files have
    them; bench/bench_view_robot_meshes.py compares the two)."""
    root = URDF_DIR

    def handler(fname: str) -> str:
        return str(root / fname.removeprefix("package://"))

    urdf = yourdfpy.URDF.load(str(root / Path(panda.URDF).name), filename_handler=handler, load_meshes=True,
                              build_scene_graph=True)
    for mesh in () if textures else urdf.scene.geometry.values():
        # Vertex colours sampled from the texture, instead of the texture: 39 of the 41
        # meshes each carry a 1024x1024 texture atlas, which the browser decodes and
        # mipmaps once per mesh (in software WebGL that dominated the first frame,
        # docs/view.md); the atlas holds the Panda's flat white, grey and black.
        if isinstance(mesh.visual, trimesh.visual.TextureVisuals):
            mesh.visual = mesh.visual.to_color()
    return urdf


def _segments(pairs) -> np.ndarray:
    return np.array(pairs, dtype=np.float32).reshape(-1, 2, 3)


def _markdown_belief(timeline: RequestTimeline, belief: np.ndarray, excluded) -> str:
    lines = ["| | object | belief |", "| --- | --- | --- |"]
    for i, (oid, p) in enumerate(timeline.top(belief, TOP_N), 1):
        note = " (excluded)" if oid in excluded else ""
        lines.append(f"| {i} | **{oid}** {timeline.describe(oid)}{note} | {p:.3f} {'█' * int(round(20 * p))} |")
    return "\n".join(lines)


class ViewerPage:
    """The page of one request timeline on ``server`` (see the module docstring).

    ``robot=False`` leaves the Panda out (the browser test shows a check failing so);
    ``urdf`` shows that yourdfpy URDF as the Panda instead of :func:`load_panda_urdf`'s.
    """

    def __init__(self, server: viser.ViserServer, timeline: RequestTimeline, *, robot: bool = True,
                 title: str | None = None, urdf: yourdfpy.URDF | None = None):
        self.server, self.timeline = server, timeline
        self._lock = threading.RLock()
        self._playing = threading.Event()
        self._player: threading.Thread | None = None
        self._closed = threading.Event()
        self.t = timeline.start_t
        self._build_scene(robot, urdf)
        self._build_panel(title or timeline.title)
        self.show(self.t)

    # -- building ------------------------------------------------------------------
    def _build_scene(self, robot: bool, urdf: yourdfpy.URDF | None = None) -> None:
        s = self.server.scene
        self.server.initial_camera.position = (-0.95, -0.6, 0.62)
        self.server.initial_camera.look_at = (0.12, 0.0, 0.12)
        self.server.initial_camera.up = (0.0, 0.0, 1.0)
        s.set_up_direction("+z")
        # No environment map: the client keeps its canvas at 5% opacity until the map's
        # HDR JPEG is decoded, which headless software WebGL never finishes; the default
        # lights and a hemisphere light keep the catalogue's colours recognisable.
        s.configure_environment_map(None)
        s.configure_default_lights(True, cast_shadow=False)
        s.add_light_hemisphere("/lights/sky", intensity=1.2)
        tx, ty = catalog.TABLE_SIZE
        s.add_box("/table", color=TABLE_RGB, dimensions=(tx, ty, 0.04), position=(0.0, 0.0, -0.02))
        self.bars = {}
        for o in self.timeline.objects:
            oid, pos = str(o["object_id"]), (float(o["x"]), float(o["y"]), float(o["z"]))
            g = catalog.geometry(o["shape"], o["size"])
            yaw = 0.0 if _nan(o.get("yaw")) else float(o["yaw"])
            if o["shape"] == "cylinder":
                s.add_cylinder(f"/blocks/{oid}", radius=g.length / 2, height=g.height, color=rgb(o["colour"]),
                               position=pos, wxyz=yaw_wxyz(yaw))
            else:
                s.add_box(f"/blocks/{oid}", color=rgb(o["colour"]), dimensions=(g.length, g.width, g.height),
                          position=pos, wxyz=yaw_wxyz(yaw))
            s.add_label(f"/labels/{oid}", oid, position=(pos[0], pos[1], pos[2] + g.height / 2 + 0.012),
                        font_screen_scale=0.7)
            # The bar grows from the table beside the block (toward the participant, -x).
            bx, by = pos[0] - g.footprint_radius - 0.012, pos[1]
            self.bars[oid] = (s.add_box(f"/belief/{oid}", color=rgb(o["colour"]), dimensions=(0.01, 0.01, 1.0),
                                        position=(bx, by, 0.0), scale=(1.0, 1.0, 1e-3)), (bx, by))
        self.robot = None
        if robot:
            s.add_frame("/robot", show_axes=False, position=(*catalog.ROBOT_BASE_XY, 0.0), wxyz=yaw_wxyz(math.pi))
            urdf = urdf if urdf is not None else load_panda_urdf()
            self.robot = ViserUrdf(self.server, urdf, root_node_name="/robot")
            self._joint_names = list(self.robot.get_actuated_joint_limits())
        hx, hy, hz = catalog.PARTICIPANT_HEAD
        self.head = s.add_icosphere("/person/head", radius=0.07, color=HEAD_RGB, position=(hx, hy, hz))
        zero = np.zeros((1, 2, 3), dtype=np.float32)
        self.head_ray = s.add_line_segments("/person/head_ray", zero, colors=HEAD_RGB, thickness=0.006)
        self.finger_rays = {h: s.add_line_segments(f"/person/{h}_ray", zero, colors=HAND_RGB[h], thickness=0.006,
                                                   visible=False) for h in HANDS}
        self.fixations = s.add_point_cloud("/person/fixations", points=np.zeros((1, 3), dtype=np.float32),
                                           colors=FIXATION_RGB, point_size=0.02, point_shape="circle",
                                           visible=False)
        self.path = s.add_line_segments("/robot_path", zero, colors=CYAN, thickness=0.005, visible=False)
        self.guess_ring = s.add_cylinder("/guess", radius=0.045, height=0.004, color=(255, 255, 255), opacity=0.6,
                                         visible=False)
        self.subtitle = s.add_label("/subtitle", "", position=(hx + 0.25, hy, hz + 0.2), font_screen_scale=1.1)
        self.phase_label = s.add_label("/phase", "", position=(catalog.ROBOT_BASE_XY[0], 0.0, 0.95))

    def _build_panel(self, title: str) -> None:
        g = self.server.gui
        g.configure_theme(control_width="large")
        self.title_md = g.add_markdown(self._title_text(title))
        self._driving = False
        self._marks: tuple = ()
        self._make_slider(order=None)
        self.play_button = g.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
        self.status = g.add_markdown("")
        self.speech = g.add_markdown("")
        self.belief_md = g.add_markdown("")
        self.plot = g.add_uplot(*self._plot_data(), title="belief over request time", aspect=1.6)

        @self.play_button.on_click
        def _(event) -> None:
            self.toggle_play()

    def _make_slider(self, order: float | None) -> None:
        """The time slider, with the timeline's events as marks.  viser has no public way to
        change a slider's marks, so a live page replaces the slider (in the same place) when
        the marks change."""
        tl = self.timeline
        self._marks = tl.slider_marks()
        self.slider = self.server.gui.add_slider(
            "request time (s)", min=tl.start_t, max=max(tl.end_t, tl.start_t + 0.1), step=0.01,
            initial_value=min(max(self.t, tl.start_t), max(tl.end_t, tl.start_t + 0.1)),
            marks=self._marks or None, order=order)

        @self.slider.on_update
        def _(event) -> None:
            if not self._driving:
                self.show(float(event.target.value))

    def _title_text(self, title: str) -> str:
        tl = self.timeline
        target = f"  \ntarget {tl.target_id} ({tl.describe(tl.target_id)})" if tl.target_id in tl.object_ids else ""
        return f"**{title}**{target}"

    def set_timeline(self, timeline: RequestTimeline, title: str | None = None) -> None:
        """Shows another request of the same scene (live: the next request)."""
        if timeline.object_ids != self.timeline.object_ids:
            raise ValueError("ViewerPage.set_timeline: the new timeline's scene has other objects")
        with self._lock:
            self.timeline = timeline
            self.title_md.content = self._title_text(title or timeline.title)
            self.refresh(follow=False)
            self.show(timeline.start_t)

    def _plot_data(self):
        """(data, series) of the uplot: the objects ever in the top TOP_N, over the rows' t."""
        tl = self.timeline
        t = np.array(tl.t if tl.t else [0.0, 0.0], dtype=float)
        if len(t) == 1:
            t = np.array([t[0], t[0]])
        if tl.beliefs:
            B = np.array(tl.beliefs)
            chosen = [tl.object_ids[i] for i in np.argsort(-B.max(axis=0), kind="stable")[:TOP_N]]
            cols = [B[:, tl.object_ids.index(o)] for o in chosen]
            if len(cols[0]) == 1:
                cols = [np.repeat(c, 2) for c in cols]
        else:
            chosen, cols = [tl.object_ids[0]], [np.full(2, 1.0 / len(tl.object_ids))]
        series = (uplot.Series(label="t (s)"),) + tuple(
            uplot.Series(label=o, stroke=SERIES_RGB[i % len(SERIES_RGB)], width=2) for i, o in enumerate(chosen))
        return (t, *cols), series

    # -- drawing -------------------------------------------------------------------
    def show(self, t: float) -> None:
        """Draws request time ``t`` (clamped to the timeline)."""
        with self._lock:
            tl = self.timeline
            t = float(min(max(t, tl.start_t), max(tl.end_t, tl.start_t)))
            self.t = t
            f = tl.frame(t)
            if f.head is not None:
                origin, d = f.head
                self.head.position = origin
                self.head_ray.points = _segments([origin, ray_end(origin, d)])
                self.head_ray.visible = True
            else:
                self.head_ray.visible = False
            for h in HANDS:
                ray = self.finger_rays[h]
                if h in f.fingers:
                    tip, d = f.fingers[h]
                    ray.points = _segments([tip, ray_end(tip, d)])
                ray.visible = h in f.fingers
            if len(f.fixations):
                self.fixations.points = f.fixations.astype(np.float32)
            self.fixations.visible = bool(len(f.fixations))
            for oid, (bar, _xy) in self.bars.items():
                p = float(f.belief[tl.object_ids.index(oid)])
                h = max(BAR_HEIGHT_M * p, 1e-3)
                bar.scale = (1.0, 1.0, h)
                bar.position = (*_xy, h / 2)
                bar.visible = oid not in f.excluded
            if self.robot is not None:
                cfg = dict(zip(panda.ARM_JOINT_NAMES, f.arm))
                self.robot.update_cfg(np.array([cfg.get(n, panda.FINGER_OPEN) for n in self._joint_names]))
            g = f.guess
            if g is not None and len(g.ee_path) > 1:
                self.path.points = _segments(np.stack([g.ee_path[:-1], g.ee_path[1:]], axis=1))
                o = tl.objects[tl.object_ids.index(g.object_id)]
                self.guess_ring.position = (float(o["x"]), float(o["y"]), 0.002)
            self.path.visible = self.guess_ring.visible = g is not None and len(g.ee_path) > 1
            self.subtitle.text = f'"{f.speech}"' if f.speech else ""
            self.phase_label.text = f.phase
            self.status.content = (f"t = {t:.2f} s · row {f.row + 1} of {len(tl.rows)} · robot: {f.phase}"
                                   + (f" · excluded: {', '.join(f.excluded)}" if f.excluded else ""))
            self.speech.content = f"speech: *{f.speech}*" if f.speech else "speech: (nothing yet)"
            self.belief_md.content = _markdown_belief(tl, f.belief, f.excluded)
            if abs(float(self.slider.value) - t) > 1e-9:
                self._driving = True
                try:
                    self.slider.value = t
                finally:
                    self._driving = False

    def refresh(self, follow: bool = True) -> None:
        """After the timeline grew (live): the slider's range and marks, the plot; with
        ``follow`` the page jumps to the newest moment."""
        with self._lock:
            tl = self.timeline
            self._driving = True
            try:
                if tl.slider_marks() != self._marks:
                    order = self.slider.order
                    self.slider.remove()
                    self._make_slider(order)
                self.slider.min = tl.start_t
                self.slider.max = max(tl.end_t, tl.start_t + 0.1)
            finally:
                self._driving = False
            data, series = self._plot_data()
            self.plot.series = series
            self.plot.data = data
            self.show(tl.end_t if follow else self.t)

    # -- playing -------------------------------------------------------------------
    def toggle_play(self) -> None:
        if self._playing.is_set():
            self._playing.clear()
            self.play_button.label = "Play"
            return
        if self.t >= self.timeline.end_t - 1e-6:
            self.show(self.timeline.start_t)
        self._playing.set()
        self.play_button.label = "Pause"
        if self._player is None or not self._player.is_alive():
            self._player = threading.Thread(target=self._play, name="mrfetch-view-player", daemon=True)
            self._player.start()

    def _play(self) -> None:
        last = time.perf_counter()
        while self._playing.is_set() and not self._closed.is_set():
            time.sleep(PLAY_DT_S)
            now = time.perf_counter()
            t = self.t + (now - last)
            last = now
            self.show(t)
            if t >= self.timeline.end_t:
                self._playing.clear()
                self.play_button.label = "Play"

    def close(self) -> None:
        self._playing.clear()
        self._closed.set()


def _nan(v) -> bool:
    try:
        return v is None or v == "" or math.isnan(float(v))
    except (TypeError, ValueError):
        return True

