"""The mixed-reality preview, off-screen: what the participant's headset showed.

The study's headset ringed the block to request in orange, marked the robot's
guess with a white cylinder and let a virtual robot play the picking motion
before the participant confirmed (paper, Figs. 3 and 4).  :func:`render_preview`
draws that view of a :class:`planner.World` with PyBullet, headless:

- from the participant's head (``camera="first_person"``: eye at the head,
  looking along the facing ray, up from the head roll, 60 deg horizontal field
  of view) or from an overview camera like the wizard's interface
  (``camera="overview"``, which also shows the head as a white box and where its
  facing ray meets the table as a blue disc);
- the target's orange ring, the guess's white cylinder and a few ghost arms
  along the planned path, composited semi-transparently (the TinyRenderer
  ignores alpha) from a second render of the virtual content, depth-tested
  against the scene so real blocks and the real arm occlude it;
- the end-effector path as a line, the top beliefs as bars, the speech
  hypothesis as text and a legend, drawn with OpenCV.

Rendering never touches the world's own clients beyond reading poses: the
preview keeps two PyBullet clients of its own per world (``world._preview_cache``),
a mirror of the scene and one for the virtual content, and copies block poses
and joint angles into them before each render.  That is also why the EGL plugin
can be used on request: it is loaded into those clients before any body is
created there (``renderer="egl"``; ``"auto"`` picks it when a GPU is present).

Speed (TinyRenderer, see docs/benchmarks.md): the table, floor and room are not
rasterised by PyBullet (its large triangles are the slowest part of a
TinyRenderer frame) but drawn from the table's own box visuals with numpy and
OpenCV, with the same lighting formula; ghost arms use the Panda's coarse
collision meshes.
"""
from __future__ import annotations

import atexit
import importlib.util
import math
import os
import shutil
import tempfile
import textwrap
import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pybullet as p
import pybullet_data

from fusion.data.head_pose import check_head_pose, head_rotation, ray_angles
from planner import panda
from robot_assets import block_path, catalog

CAMERAS = ("first_person", "overview")
RENDERERS = ("tiny", "egl", "auto")
DEFAULT_SIZE = (640, 480)  # (width, height)
FIRST_PERSON_HFOV_DEG = 60.0  # horizontal; a HoloLens 1 shows holograms in only ~30 deg of it
NEAR, FAR = 0.02, 8.0  # clip planes (m)
# The virtual content (semi-transparent ghosts and markers) is rendered at half
# resolution and scaled up: TinyRenderer time goes with pixels, the holograms are
# soft anyway, and the markers get crisp full-resolution outlines on top.
VIRTUAL_SCALE = 0.5

# TinyRenderer lighting, passed explicitly so the numpy-drawn table matches it.
LIGHT_DIRECTION = (0.4, -0.3, 1.0)  # toward the light, world frame
AMBIENT, DIFFUSE, SPECULAR = 0.6, 0.35, 0.05

# Overview camera: above the participant's right, looking over the table at the
# robot (the wizard's interface showed the table, the participant and the robot).
OVERVIEW_EYE = (-1.05, -1.0, 1.2)
OVERVIEW_TARGET = (0.05, 0.05, 0.12)
OVERVIEW_FOV_Y_DEG = 48.0

# Marker geometry (m): around the block's footprint circle.
RING_GAP, RING_WIDTH, RING_LIFT = 0.010, 0.014, 0.0015
CYLINDER_GAP, CYLINDER_EXTRA_HEIGHT = 0.006, 0.025
HEAD_BOX_HALF_EXTENTS = (0.015, 0.08, 0.05)  # a flat rectangle facing along the head's x
HEAD_DISC_RADIUS = 0.03

ROOM_TOP, ROOM_BOTTOM = (70, 74, 82), (128, 132, 140)  # wall gradient (RGB)
FLOOR_RGB = (96, 92, 88)


@dataclass(frozen=True)
class Style:
    """Colours (RGB, 0-255) and opacities of the virtual content."""

    ring_rgb: tuple[int, int, int] = (255, 128, 0)  # the instructed target (orange)
    ring_alpha: float = 0.9
    guess_rgb: tuple[int, int, int] = (255, 255, 255)  # the robot's guess (white)
    guess_alpha: float = 0.55
    ghost_rgb: tuple[int, int, int] = (90, 200, 255)  # the virtual robot's poses
    ghost_alpha: tuple[float, float] = (0.3, 0.55)  # first and last ghost along the path
    path_rgb: tuple[int, int, int] = (0, 255, 255)  # end-effector path line
    path_thickness: int = 2
    head_rgb: tuple[int, int, int] = (255, 255, 255)
    head_alpha: float = 0.9
    head_ray_rgb: tuple[int, int, int] = (40, 110, 255)  # blue, as in the wizard's interface
    n_bars: int = 5  # beliefs shown
    decision_threshold: float = 0.85  # drawn on the belief bars


DEFAULT_STYLE = Style()


# ----------------------------------------------------------------------------- cameras

@dataclass(frozen=True)
class Camera:
    """A pinhole camera in the table frame.  ``fov_y_deg`` is the vertical field of view."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float]
    fov_y_deg: float
    width: int
    height: int
    near: float = NEAR
    far: float = FAR

    def __post_init__(self):
        if self.width < 8 or self.height < 8:
            raise ValueError(f"Camera: image size {self.width}x{self.height} is too small (at least 8x8)")
        fwd = np.subtract(self.target, self.eye)
        if np.linalg.norm(fwd) < 1e-9:
            raise ValueError("Camera: eye and target coincide")
        if np.linalg.norm(np.cross(fwd, self.up)) < 1e-9 * np.linalg.norm(fwd) * np.linalg.norm(self.up):
            raise ValueError("Camera: up vector is parallel to the viewing direction")

    @property
    def size(self) -> tuple[int, int]:
        return self.width, self.height

    def view_matrix(self) -> np.ndarray:
        """4x4 world-to-camera matrix (OpenGL lookAt: camera looks down its -z)."""
        eye = np.asarray(self.eye, float)
        f = np.subtract(self.target, eye)
        f /= np.linalg.norm(f)
        s = np.cross(f, self.up)
        s /= np.linalg.norm(s)
        u = np.cross(s, f)
        m = np.eye(4)
        m[0, :3], m[1, :3], m[2, :3] = s, u, -f
        m[:3, 3] = -m[:3, :3] @ eye
        return m

    def projection_matrix(self) -> np.ndarray:
        """4x4 OpenGL perspective matrix (gluPerspective)."""
        t = 1.0 / math.tan(math.radians(self.fov_y_deg) / 2.0)
        n, f = self.near, self.far
        m = np.zeros((4, 4))
        m[0, 0] = t / (self.width / self.height)
        m[1, 1] = t
        m[2, 2] = (f + n) / (n - f)
        m[2, 3] = 2.0 * f * n / (n - f)
        m[3, 2] = -1.0
        return m

    def pybullet_matrices(self) -> tuple[list[float], list[float]]:
        """The two matrices as PyBullet takes them (16 floats, column-major)."""
        return (self.view_matrix().T.reshape(-1).tolist(), self.projection_matrix().T.reshape(-1).tolist())

    @property
    def focal_px(self) -> float:
        """Focal length in pixels (square pixels)."""
        return 0.5 * self.height / math.tan(math.radians(self.fov_y_deg) / 2.0)


def nominal_head_pose(look_at: Sequence[float] = (0.0, 0.0, 0.0)):
    """The seated participant's nominal head (catalog.PARTICIPANT_HEAD) looking at ``look_at``, level."""
    h = np.asarray(catalog.PARTICIPANT_HEAD, float)
    pitch, yaw = ray_angles(np.asarray(look_at, float) - h)
    return (tuple(h), 0.0, float(pitch), float(yaw))


def first_person_camera(head_pose, size: Sequence[int] = DEFAULT_SIZE,
                        hfov_deg: float = FIRST_PERSON_HFOV_DEG) -> Camera:
    """The headset's view: eye at the head centre, along the facing ray, up from the roll."""
    xyz, roll, pitch, yaw = check_head_pose(head_pose)
    w, h = int(size[0]), int(size[1])
    r = head_rotation(roll, pitch, yaw)
    fov_y = 2.0 * math.degrees(math.atan(math.tan(math.radians(hfov_deg) / 2.0) * h / w))
    return Camera(tuple(xyz), tuple(xyz + r[:, 0]), tuple(r[:, 2]), fov_y, w, h)


def overview_camera(size: Sequence[int] = DEFAULT_SIZE) -> Camera:
    """A fixed view over the table, the participant and the robot (the operator's interface)."""
    return Camera(OVERVIEW_EYE, OVERVIEW_TARGET, (0.0, 0.0, 1.0), OVERVIEW_FOV_Y_DEG, int(size[0]), int(size[1]))


def make_camera(camera="first_person", *, head_pose=None, size: Sequence[int] = DEFAULT_SIZE) -> Camera:
    """A :class:`Camera` from a name in CAMERAS (or a Camera, returned as is).

    ``first_person`` without a head pose uses :func:`nominal_head_pose`.
    """
    if isinstance(camera, Camera):
        return camera
    if camera == "first_person":
        return first_person_camera(head_pose if head_pose is not None else nominal_head_pose(), size)
    if camera == "overview":
        return overview_camera(size)
    raise ValueError(f"unknown camera {camera!r}; choose from {', '.join(CAMERAS)} or pass a Camera")


def project(camera_or_world, points_xyz, *, return_depth: bool = False):
    """Pixel coordinates ``(N, 2)`` (u right, v down; pixel centres at +0.5) of
    world points, from the camera's view and projection matrices.

    ``camera_or_world`` is a :class:`Camera`, or a World after a render (the
    camera of its last :func:`render_preview` or :func:`render_clip`).  Points
    behind the camera come out NaN.  With ``return_depth`` also returns their
    distance along the viewing axis (m).
    """
    cam = camera_or_world
    if not isinstance(cam, Camera):
        cache = getattr(camera_or_world, "_preview_cache", None) or {}
        cam = cache.get("last_camera")
        if cam is None:
            raise ValueError("project: pass a Camera, or a World that has been rendered")
    pts = np.atleast_2d(np.asarray(points_xyz, dtype=float))
    if pts.shape[-1] != 3:
        raise ValueError(f"project: points must have 3 coordinates, got shape {pts.shape}")
    hom = np.c_[pts, np.ones(len(pts))]
    eye_space = hom @ cam.view_matrix().T
    clip = eye_space @ cam.projection_matrix().T
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc = clip[:, :2] / clip[:, 3:4]
    uv = np.c_[(ndc[:, 0] + 1.0) * 0.5 * cam.width, (1.0 - ndc[:, 1]) * 0.5 * cam.height]
    depth = -eye_space[:, 2]
    uv[depth <= 0.0] = np.nan
    return (uv, depth) if return_depth else uv


# ----------------------------------------------------------------------------- the stage

def _egl_plugin() -> str | None:
    spec = importlib.util.find_spec("eglRenderer")
    return spec.origin if spec is not None and spec.origin else None


def gpu_present() -> bool:
    """Whether a GPU device node is visible (NVIDIA or a DRM render node)."""
    if os.path.exists("/dev/nvidia0"):
        return True
    try:
        return any(n.startswith("renderD") for n in os.listdir("/dev/dri"))
    except OSError:
        return False


def resolve_renderer(renderer: str) -> str:
    """``"tiny"`` or ``"egl"``: ``"auto"`` is EGL when the plugin exists and a GPU is present
    (or MRFETCH_RENDERER=egl), else the TinyRenderer."""
    if renderer not in RENDERERS:
        raise ValueError(f"unknown renderer {renderer!r}; choose from {', '.join(RENDERERS)}")
    if renderer != "auto":
        return renderer
    forced = os.environ.get("MRFETCH_RENDERER", "")
    if forced in ("tiny", "egl"):
        return forced
    return "egl" if _egl_plugin() is not None and gpu_present() else "tiny"


_TMP: dict[str, Path] = {}


def _ghost_urdf() -> Path:
    """The Panda URDF with its collision meshes as visuals (coarse and fast to rasterise),
    written once per process to a temporary folder (removed at exit)."""
    if "ghost" not in _TMP:
        src = Path(pybullet_data.getDataPath()) / panda.URDF
        text = src.read_text().replace("meshes/visual/", "meshes/collision/")
        text = text.replace("package://", f"{src.parent.as_posix()}/")
        path = _tmp_folder() / "panda_ghost.urdf"
        path.write_text(text)
        _TMP["ghost"] = path
    return _TMP["ghost"]


def _tmp_folder() -> Path:
    if "folder" not in _TMP:
        folder = Path(tempfile.mkdtemp(prefix="mrfetch-preview-"))
        atexit.register(shutil.rmtree, folder, True)
        _TMP["folder"] = folder
    return _TMP["folder"]


def _annulus_obj(r0: float, r1: float, n: int = 48) -> Path:
    """A flat ring (z = 0, facing +z) as an OBJ file.  A file rather than
    ``createVisualShape(vertices=...)``, which the EGL renderer cannot draw."""
    path = _tmp_folder() / f"ring_{r0:.5f}_{r1:.5f}_{n}.obj"
    if not path.is_file():
        a = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
        lines = []
        for ang in a:
            lines += [f"v {r0 * np.cos(ang):.6f} {r0 * np.sin(ang):.6f} 0",
                      f"v {r1 * np.cos(ang):.6f} {r1 * np.sin(ang):.6f} 0"]
        lines.append("vn 0 0 1")
        for i in range(n):
            j = (i + 1) % n
            a0, a1, b0, b1 = 2 * i + 1, 2 * i + 2, 2 * j + 1, 2 * j + 2
            lines += [f"f {a0}//1 {a1}//1 {b1}//1", f"f {a0}//1 {b1}//1 {b0}//1"]
        path.write_text("\n".join(lines) + "\n")
    return path


def _disconnect(clients: list[int]) -> None:
    for c in clients:
        try:
            p.disconnect(physicsClientId=c)
        except p.error:
            pass


_PARKED = (0.0, 0.0, -50.0)  # where unused virtual bodies wait, far below the floor


class _Stage:
    """Two PyBullet clients of the preview's own that mirror one World: ``scene``
    (table-less copy of the blocks and the Panda, moved to match the world at
    each render) and ``virtual`` (markers and ghost arms, rendered separately so
    they can be composited semi-transparently)."""

    def __init__(self, world, renderer: str):
        self.renderer = renderer
        self.clients: list[int] = []
        self.scene = self._connect()
        self.virtual = self._connect()
        wc = world.client
        base_pos, base_orn = p.getBasePositionAndOrientation(world.robot, physicsClientId=wc)
        self.base = (base_pos, base_orn)
        self.robot = p.loadURDF(str(Path(pybullet_data.getDataPath()) / panda.URDF), base_pos, base_orn,
                                useFixedBase=True, physicsClientId=self.scene)
        self.joints = tuple(world.arm_joints) + tuple(world.finger_joints)
        self.arm_joints = tuple(world.arm_joints)
        self.grasp_link = world.grasp_link
        self.blocks: dict[str, int] = {}
        for oid, row in world.objects.items():
            body = p.loadURDF(str(block_path(row["shape"], row["size"])), useFixedBase=True,
                              physicsClientId=self.scene)
            p.changeVisualShape(body, -1, rgbaColor=catalog.RGBA[row["colour"]], physicsClientId=self.scene)
            self.blocks[oid] = body
        self.obstacles: dict[int, int] = {}
        self.table_boxes = self._table_boxes(world)
        self.ghosts: list[int] = []
        self.markers: dict[tuple, int] = {}
        self.alpha_of: dict[int, float] = {}  # virtual body -> opacity in the current frame
        self.extent_of: dict[int, tuple | None] = {}

    def _connect(self) -> int:
        c = p.connect(p.DIRECT)
        self.clients.append(c)
        if self.renderer == "egl":
            plugin = _egl_plugin()
            if plugin is None:
                raise RuntimeError("renderer='egl': PyBullet's eglRenderer plugin is not installed")
            if p.loadPlugin(plugin, "_eglRendererPlugin", physicsClientId=c) < 0:
                raise RuntimeError("renderer='egl': loading PyBullet's eglRenderer plugin failed "
                                   "(no EGL device?); use renderer='tiny'")
        return c

    @staticmethod
    def _table_boxes(world) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The table's box visuals as (centre (3,), rotation (3,3), half extents (3,)), lowest first."""
        pos, orn = p.getBasePositionAndOrientation(world.table, physicsClientId=world.client)
        rb = np.array(p.getMatrixFromQuaternion(orn, physicsClientId=world.client)).reshape(3, 3)
        boxes = []
        for vs in p.getVisualShapeData(world.table, physicsClientId=world.client):
            if vs[2] != p.GEOM_BOX:
                continue
            rl = np.array(p.getMatrixFromQuaternion(vs[6], physicsClientId=world.client)).reshape(3, 3)
            boxes.append((np.asarray(pos) + rb @ np.asarray(vs[5]), rb @ rl, 0.5 * np.asarray(vs[3]),
                          np.asarray(vs[7][:3])))
        boxes.sort(key=lambda b: b[0][2] + abs(b[1] @ b[2])[2])  # top faces drawn last
        return boxes

    # -- keeping up with the world ------------------------------------------
    def sync(self, world) -> None:
        wc = world.client
        for oid, body in self.blocks.items():
            pos, orn = p.getBasePositionAndOrientation(world.body_of(oid), physicsClientId=wc)
            p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=self.scene)
        states = p.getJointStates(world.robot, self.joints, physicsClientId=wc)
        self.set_robot([s[0] for s in states], joints=self.joints)
        for body in getattr(world, "obstacles", ()):
            if body not in self.obstacles:
                self.obstacles[body] = self._mirror_box(world, body)
            if self.obstacles[body] is not None:
                pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=wc)
                p.resetBasePositionAndOrientation(self.obstacles[body], pos, orn, physicsClientId=self.scene)

    def _mirror_box(self, world, body: int) -> int | None:
        shapes = p.getVisualShapeData(body, physicsClientId=world.client)
        if not shapes or shapes[0][2] != p.GEOM_BOX:
            return None  # only boxes (World.add_box) are mirrored
        vs = p.createVisualShape(p.GEOM_BOX, halfExtents=[0.5 * d for d in shapes[0][3]],
                                 rgbaColor=list(shapes[0][7]), physicsClientId=self.scene)
        return p.createMultiBody(0.0, -1, vs, physicsClientId=self.scene)

    def show_only(self, robot: bool, blocks: bool) -> None:
        """Parks the mirror's robot and/or blocks out of view (the clip renders them apart)."""
        p.resetBasePositionAndOrientation(self.robot, *(self.base if robot else (_PARKED, (0, 0, 0, 1))),
                                          physicsClientId=self.scene)
        if not blocks:
            for body in [*self.blocks.values(), *(b for b in self.obstacles.values() if b is not None)]:
                p.resetBasePositionAndOrientation(body, _PARKED, (0, 0, 0, 1), physicsClientId=self.scene)

    def robot_window(self, cam: Camera, pad: int = 4):
        """Pixel rectangle that contains the mirror robot (from its links' bounding boxes), or None."""
        corners = []
        signs = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)], dtype=float)
        for link in range(-1, p.getNumJoints(self.robot, physicsClientId=self.scene)):
            lo, hi = (np.asarray(v) for v in p.getAABB(self.robot, link, physicsClientId=self.scene))
            corners.append(lo + signs * (hi - lo))
        uv = project(cam, np.concatenate(corners))
        if not np.all(np.isfinite(uv)):
            return (0, 0, cam.width, cam.height)
        u0, v0 = np.maximum(np.floor(uv.min(axis=0)).astype(int) - pad, 0)
        u1, v1 = np.minimum(np.ceil(uv.max(axis=0)).astype(int) + pad, [cam.width, cam.height])
        return None if (u1 - u0 < 2 or v1 - v0 < 2) else (int(u0), int(v0), int(u1), int(v1))

    def set_robot(self, q, joints=None) -> None:
        for j, v in zip(joints or self.arm_joints, q):
            p.resetJointState(self.robot, j, float(v), 0.0, physicsClientId=self.scene)

    def ee_positions(self, qs: np.ndarray) -> np.ndarray:
        """Grasp-point positions of configurations, by the virtual client's own Panda."""
        body = self.ghost(0)
        out = np.empty((len(qs), 3))
        for k, q in enumerate(qs):
            for j, v in zip(self.arm_joints, q):
                p.resetJointState(body, j, float(v), 0.0, physicsClientId=self.virtual)
            out[k] = p.getLinkState(body, self.grasp_link, computeForwardKinematics=True,
                                    physicsClientId=self.virtual)[4]
        return out

    # -- virtual bodies -------------------------------------------------------
    def ghost(self, k: int) -> int:
        while len(self.ghosts) <= k:
            body = p.loadURDF(str(_ghost_urdf()), *self.base, useFixedBase=True, physicsClientId=self.virtual)
            for link in range(-1, p.getNumJoints(body, physicsClientId=self.virtual)):
                p.changeVisualShape(body, link, rgbaColor=[*(np.array(DEFAULT_STYLE.ghost_rgb) / 255.0), 1.0],
                                    physicsClientId=self.virtual)
            self.ghosts.append(body)
        return self.ghosts[k]

    def marker(self, kind: str, key, make) -> int:
        if (kind, key) not in self.markers:
            self.markers[(kind, key)] = p.createMultiBody(0.0, -1, make(), basePosition=_PARKED,
                                                          physicsClientId=self.virtual)
        return self.markers[(kind, key)]

    def park_all(self) -> None:
        for body in [*self.ghosts, *self.markers.values()]:
            p.resetBasePositionAndOrientation(body, _PARKED, (0, 0, 0, 1), physicsClientId=self.virtual)
        self.alpha_of = {}
        self.extent_of = {}

    def place(self, body: int, pos, orn=(0, 0, 0, 1), alpha: float = 1.0, radius: float | None = None) -> None:
        """Shows a virtual body; ``radius`` bounds a marker's extent around ``pos`` (None: the
        body's links' bounding boxes, exact for the ghosts whose visuals are their collision meshes)."""
        p.resetBasePositionAndOrientation(body, [float(v) for v in pos], orn, physicsClientId=self.virtual)
        self.alpha_of[body] = float(alpha)
        self.extent_of[body] = None if radius is None else (np.asarray(pos, float), float(radius))

    def extent_points(self) -> np.ndarray:
        """Corners of boxes that contain all shown virtual bodies (world frame)."""
        boxes = []
        for body in self.alpha_of:
            ext = self.extent_of.get(body)
            if ext is None:
                for link in range(-1, p.getNumJoints(body, physicsClientId=self.virtual)):
                    lo, hi = p.getAABB(body, link, physicsClientId=self.virtual)
                    boxes.append((np.asarray(lo), np.asarray(hi)))
            else:
                boxes.append((ext[0] - ext[1], ext[0] + ext[1]))
        signs = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)], dtype=float)
        return np.concatenate([lo + signs * (hi - lo) for lo, hi in boxes]) if boxes else np.zeros((0, 3))

    # -- drawing --------------------------------------------------------------
    def capture(self, client: int, cam: Camera, window=None, scale: float = 1.0):
        """RGB, depth buffer and segmentation of the camera's image, or of the pixel
        rectangle ``window = (u0, v0, u1, v1)`` of it (same depth values as the full image),
        rendered with ``scale`` times as many pixels per side."""
        view, proj = cam.pybullet_matrices()
        if window is None:
            window = (0, 0, cam.width, cam.height)
        u0, v0, u1, v1 = window
        width, height = max(1, int(math.ceil((u1 - u0) * scale))), max(1, int(math.ceil((v1 - v0) * scale)))
        if window != (0, 0, cam.width, cam.height):
            # Off-axis sub-frustum: scale and shift NDC x, y; z and w (so depth) unchanged.
            sx, sy = (u1 - u0) / cam.width, (v1 - v0) / cam.height
            cx, cy = (u0 + u1) / cam.width - 1.0, 1.0 - (v0 + v1) / cam.height
            t = np.array([[1 / sx, 0, 0, -cx / sx], [0, 1 / sy, 0, -cy / sy], [0, 0, 1, 0], [0, 0, 0, 1]])
            proj = (t @ cam.projection_matrix()).T.reshape(-1).tolist()
        kw = {}
        if self.renderer == "tiny":
            kw = dict(renderer=p.ER_TINY_RENDERER, lightDirection=list(LIGHT_DIRECTION), shadow=0,
                      lightAmbientCoeff=AMBIENT, lightDiffuseCoeff=DIFFUSE, lightSpecularCoeff=SPECULAR)
        else:
            kw = dict(renderer=p.ER_BULLET_HARDWARE_OPENGL)
        _, _, rgba, depth, seg = p.getCameraImage(width, height, view, proj, physicsClientId=client, **kw)
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
        depth = np.asarray(depth, dtype=np.float32).reshape(height, width)
        seg = np.asarray(seg, dtype=np.int32).reshape(height, width)
        return rgba[..., :3], depth, seg

    def close(self) -> None:
        _disconnect(self.clients)
        self.clients = []


def stage_of(world, renderer: str) -> _Stage:
    if getattr(world, "closed", False):
        raise ValueError("render: the World is closed")
    cache = getattr(world, "_preview_cache", None)
    if cache is None:
        cache = world._preview_cache = {}
    name = resolve_renderer(renderer)
    if name not in cache:
        cache[name] = _Stage(world, name)
        # Disconnect our clients when the world goes away (or at release()).
        cache.setdefault("_finalizers", []).append(weakref.finalize(world, _disconnect, list(cache[name].clients)))
    stage = cache[name]
    stage.sync(world)
    return stage


def release(world) -> None:
    """Disconnects the preview's clients of ``world`` (they are also freed when it is garbage-collected)."""
    cache = getattr(world, "_preview_cache", None) or {}
    for fin in cache.pop("_finalizers", []):
        fin()
    for key in [k for k, v in cache.items() if isinstance(v, _Stage)]:
        cache.pop(key)


# ----------------------------------------------------------------------------- backdrop

def _shade(rgb, normal) -> np.ndarray:
    light = np.asarray(LIGHT_DIRECTION, float)
    light /= np.linalg.norm(light)
    k = AMBIENT + DIFFUSE * max(0.0, float(np.dot(normal, light)))
    return np.clip(np.asarray(rgb, float) * k, 0.0, 1.0)


def _clip_near(poly_cam: np.ndarray, near: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a camera-space polygon to z <= -near."""
    out = []
    n = len(poly_cam)
    for i in range(n):
        a, b = poly_cam[i], poly_cam[(i + 1) % n]
        ina, inb = a[2] <= -near, b[2] <= -near
        if ina:
            out.append(a)
        if ina != inb:
            t = (-near - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out)


def _fill_polygon(img: np.ndarray, cam: Camera, view: np.ndarray, proj: np.ndarray, pts_world: np.ndarray,
                  rgb255) -> None:
    cam_pts = np.c_[pts_world, np.ones(len(pts_world))] @ view.T
    cam_pts = _clip_near(cam_pts[:, :3], cam.near)
    if len(cam_pts) < 3:
        return
    clip = np.c_[cam_pts, np.ones(len(cam_pts))] @ proj.T
    ndc = clip[:, :2] / clip[:, 3:4]
    uv = np.c_[(ndc[:, 0] + 1.0) * 0.5 * cam.width, (1.0 - ndc[:, 1]) * 0.5 * cam.height]
    uv = np.clip(uv, -1e5, 1e5)
    cv2.fillPoly(img, [np.round(uv * 16.0).astype(np.int32)], tuple(int(c) for c in rgb255),
                 lineType=cv2.LINE_AA, shift=4)


_BOX_FACES = ((0, +1), (0, -1), (1, +1), (1, -1), (2, +1), (2, -1))


def _backdrop(stage: _Stage, cam: Camera) -> np.ndarray:
    """Room, floor and table, drawn with numpy/OpenCV (see the module docstring)."""
    w, h = cam.width, cam.height
    t = np.linspace(0.0, 1.0, h)[:, None]
    col = ((1.0 - t) * np.array(ROOM_TOP, float) + t * np.array(ROOM_BOTTOM, float)).astype(np.uint8)
    img = cv2.resize(col[:, None, :], (w, h), interpolation=cv2.INTER_NEAREST)
    view, proj = cam.view_matrix(), cam.projection_matrix()
    eye = np.asarray(cam.eye, float)
    z_floor = -catalog.TABLE_HEIGHT
    floor = np.array([[-6, -6, z_floor], [6, -6, z_floor], [6, 6, z_floor], [-6, 6, z_floor]], float)
    if eye[2] > z_floor:
        _fill_polygon(img, cam, view, proj, floor, _shade(np.array(FLOOR_RGB) / 255.0, (0, 0, 1)) * 255)
    for centre, rot, half, rgb in stage.table_boxes:
        for axis, sign in _BOX_FACES:
            normal = sign * rot[:, axis]
            face_c = centre + normal * half[axis]
            if np.dot(eye - face_c, normal) <= 0.0:
                continue  # back face
            a, b = [i for i in range(3) if i != axis]
            ea, eb = rot[:, a] * half[a], rot[:, b] * half[b]
            quad = np.array([face_c - ea - eb, face_c + ea - eb, face_c + ea + eb, face_c - ea + eb])
            _fill_polygon(img, cam, view, proj, quad, _shade(rgb, normal) * 255)
    return img


# ----------------------------------------------------------------------------- plans

def plan_arrays(plan) -> tuple[np.ndarray, np.ndarray]:
    try:
        q = np.asarray(plan.waypoints, dtype=float)
        t = np.asarray(plan.times, dtype=float)
    except AttributeError:
        raise TypeError("plan must have waypoints (K, 7) and times (K,) (a planner.PickPlan)") from None
    if q.ndim != 2 or q.shape[1] != 7 or len(q) < 1 or t.shape != (len(q),):
        raise ValueError(f"plan: waypoints must be (K, 7) and times (K,); got {q.shape} and {t.shape}")
    if len(t) > 1 and np.any(np.diff(t) < 0):
        raise ValueError("plan: times must not decrease")
    return q, t


def plan_ee_path(stage: _Stage, plan, q: np.ndarray) -> np.ndarray:
    ee = getattr(plan, "ee_path", None)
    if ee is not None:
        ee = np.asarray(ee, dtype=float)
        if ee.shape == (len(q), 3):
            return ee
    return stage.ee_positions(q)


def path_fractions(n_ghosts: int) -> np.ndarray:
    """Where along the end-effector path (fraction of its length) the ghosts stand:
    evenly spaced, ending at the goal, the start left to the real arm."""
    return np.arange(1, n_ghosts + 1) / n_ghosts if n_ghosts > 0 else np.zeros(0)


def configurations_along(plan, fractions, ee_path: np.ndarray | None = None) -> np.ndarray:
    """Arm configurations (n, 7) at fractions of the end-effector path length of a
    plan (joint-space interpolation between its waypoints)."""
    q, _ = plan_arrays(plan)
    ee = np.asarray(plan.ee_path if ee_path is None else ee_path, dtype=float)
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(ee, axis=0), axis=1))]
    if s[-1] <= 0.0:  # the hand does not move: spread by waypoint index
        s = np.arange(len(q), dtype=float)
    if s[-1] <= 0.0:
        return np.repeat(q[:1], len(fractions), axis=0)
    target = np.clip(np.asarray(fractions, float), 0.0, 1.0) * s[-1]
    return np.stack([np.interp(target, s, q[:, j]) for j in range(7)], axis=1)


def configurations_at(plan, t) -> np.ndarray:
    """Arm configurations (n, 7) at times ``t`` of a plan (linear between waypoints)."""
    q, times = plan_arrays(plan)
    t = np.atleast_1d(np.asarray(t, float))
    if len(q) == 1:
        return np.repeat(q, len(t), axis=0)
    return np.stack([np.interp(t, times, q[:, j]) for j in range(7)], axis=1)


# ----------------------------------------------------------------------------- composing

def place_markers(stage: _Stage, world, guess_id, target_id, style: Style) -> None:
    for oid, kind in ((target_id, "ring"), (guess_id, "guess")):
        if oid in (None, ""):
            continue
        geo = world.geometry_of(oid)
        pos, _ = world.object_pose(oid)
        r = geo.footprint_radius
        if kind == "ring":
            def make(r=r):
                obj = _annulus_obj(r + RING_GAP, r + RING_GAP + RING_WIDTH)
                return p.createVisualShape(p.GEOM_MESH, fileName=str(obj), meshScale=[1, 1, 1],
                                           rgbaColor=[*(np.array(style.ring_rgb) / 255.0), 1],
                                           physicsClientId=stage.virtual)
            body = stage.marker("ring", (round(r, 5), style.ring_rgb), make)
            stage.place(body, (pos[0], pos[1], RING_LIFT), alpha=style.ring_alpha,
                        radius=r + RING_GAP + RING_WIDTH)
        else:
            height = geo.height + catalog.STUD_HEIGHT + CYLINDER_EXTRA_HEIGHT

            def make(r=r, height=height):
                return p.createVisualShape(p.GEOM_CYLINDER, radius=r + CYLINDER_GAP, length=height,
                                           rgbaColor=[*(np.array(style.guess_rgb) / 255.0), 1],
                                           physicsClientId=stage.virtual)
            body = stage.marker("guess", (round(r, 5), round(height, 5), style.guess_rgb), make)
            stage.place(body, (pos[0], pos[1], 0.5 * height), alpha=style.guess_alpha,
                        radius=math.hypot(r + CYLINDER_GAP, 0.5 * height))


def place_head(stage: _Stage, head_pose, style: Style) -> np.ndarray | None:
    """Head box at the head pose; returns where the facing ray meets the table (or None)."""
    xyz, roll, pitch, yaw = check_head_pose(head_pose)
    r = head_rotation(roll, pitch, yaw)
    body = stage.marker("head", style.head_rgb, lambda: p.createVisualShape(
        p.GEOM_BOX, halfExtents=list(HEAD_BOX_HALF_EXTENTS), rgbaColor=[*(np.array(style.head_rgb) / 255.0), 1],
        physicsClientId=stage.virtual))
    quat = p.getQuaternionFromEuler((roll, pitch, yaw), physicsClientId=stage.virtual)
    # getQuaternionFromEuler is extrinsic x-y-z = intrinsic z-y'-x'' (the spec's convention).
    stage.place(body, xyz, quat, alpha=style.head_alpha, radius=float(np.linalg.norm(HEAD_BOX_HALF_EXTENTS)))
    facing = r[:, 0]
    if facing[2] >= -1e-6:
        return None
    hit = xyz + facing * (-xyz[2] / facing[2])
    half_x, half_y = 0.5 * catalog.TABLE_SIZE[0], 0.5 * catalog.TABLE_SIZE[1]
    if abs(hit[0]) > half_x or abs(hit[1]) > half_y:
        return None
    disc = stage.marker("head_disc", style.head_ray_rgb, lambda: p.createVisualShape(
        p.GEOM_CYLINDER, radius=HEAD_DISC_RADIUS, length=0.002,
        rgbaColor=[*(np.array(style.head_ray_rgb) / 255.0), 1], physicsClientId=stage.virtual))
    stage.place(disc, (hit[0], hit[1], 0.001), alpha=0.85, radius=HEAD_DISC_RADIUS + 0.002)
    return hit


def virtual_layer(stage: _Stage, cam: Camera):
    """The virtual content placed in the stage, rendered: (colour (H, W, 3) float, depth buffer,
    opacity) at the camera's full size, or None when there is none."""
    if not stage.alpha_of:
        return None
    # Render only the rectangle that the virtual bodies can cover (pixels cost the most).
    uv = project(cam, stage.extent_points())
    window = None
    if len(uv) and np.all(np.isfinite(uv)):
        u0, v0 = np.maximum(np.floor(uv.min(axis=0)).astype(int) - 2, 0)
        u1, v1 = np.minimum(np.ceil(uv.max(axis=0)).astype(int) + 2, [cam.width, cam.height])
        if u1 - u0 < 2 or v1 - v0 < 2:
            return None  # all out of view
        window = (int(u0), int(v0), int(u1), int(v1))
    if window is None:
        window = (0, 0, cam.width, cam.height)
    u0, v0, u1, v1 = window
    rgb, depth, seg = stage.capture(stage.virtual, cam, window, VIRTUAL_SCALE)
    lut = np.zeros(max(stage.alpha_of) + 2, dtype=np.float32)
    for body, a in stage.alpha_of.items():
        lut[body + 1] = a
    alpha = lut[np.clip(seg + 1, 0, len(lut) - 1)]
    pre = rgb.astype(np.float32) * alpha[..., None]  # premultiplied: no halo when scaled
    size = (u1 - u0, v1 - v0)
    if rgb.shape[:2] != (size[1], size[0]):
        pre = cv2.resize(pre, size, interpolation=cv2.INTER_LINEAR)
        alpha = cv2.resize(alpha, size, interpolation=cv2.INTER_LINEAR)
        # Nearest depth, after a min filter so the soft edge pixels keep the body's depth.
        depth = cv2.resize(cv2.erode(depth, np.ones((3, 3), np.uint8)), size, interpolation=cv2.INTER_NEAREST)
    colour = pre / np.maximum(alpha, 1e-6)[..., None]
    if size != cam.size:
        full_colour = np.zeros((cam.height, cam.width, 3), np.float32)
        full_depth = np.ones((cam.height, cam.width), np.float32)
        full_alpha = np.zeros((cam.height, cam.width), np.float32)
        full_colour[v0:v1, u0:u1], full_depth[v0:v1, u0:u1], full_alpha[v0:v1, u0:u1] = colour, depth, alpha
        colour, depth, alpha = full_colour, full_depth, full_alpha
    return colour, depth, alpha


def blend_layer(img: np.ndarray, scene_depth: np.ndarray, layer) -> None:
    """Blends a :func:`virtual_layer` over ``img`` (in place) where it is nearer than the scene."""
    if layer is None:
        return
    rgb, depth, alpha = layer
    alpha = np.where(depth < scene_depth, alpha, 0.0)
    where = np.nonzero(alpha)  # blend only the covered pixels (often a small part of the image)
    a = alpha[where][:, None]
    img[where] = np.clip(img[where] * (1.0 - a) + rgb[where] * a + 0.5, 0, 255).astype(np.uint8)


def draw_polyline(img: np.ndarray, cam: Camera, pts: np.ndarray, rgb, thickness: int) -> None:
    uv = project(cam, pts)
    ok = np.all(np.isfinite(uv), axis=1)
    # Split where a point is behind the camera.
    runs, cur = [], []
    for good, q in zip(ok, uv):
        if good:
            cur.append(q)
        elif cur:
            runs.append(cur)
            cur = []
    if cur:
        runs.append(cur)
    for run in runs:
        if len(run) >= 2:
            arr = np.clip(np.round(np.asarray(run) * 16.0), -2e6, 2e6).astype(np.int32)
            cv2.polylines(img, [arr], False, tuple(int(c) for c in rgb), thickness, cv2.LINE_AA, shift=4)


def _circle(centre, radius: float, z: float, n: int = 48) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * np.pi, n + 1)
    return np.c_[centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), np.full(n + 1, z)]


def draw_head_outline(img: np.ndarray, cam: Camera, head_pose, style: Style) -> None:
    """The head box's edges at full resolution (its half-resolution fill alone looks jagged)."""
    xyz, roll, pitch, yaw = check_head_pose(head_pose)
    r = head_rotation(roll, pitch, yaw)
    half = np.asarray(HEAD_BOX_HALF_EXTENTS)
    signs = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)], dtype=float) * 2.0 - 1.0
    corners = xyz + (signs * half) @ r.T
    for i in range(8):
        for bit in (1, 2, 4):
            j = i | bit
            if j != i:
                draw_polyline(img, cam, corners[[i, j]], style.head_rgb, 1)


def draw_marker_outlines(img: np.ndarray, cam: Camera, world, guess_id, target_id, style: Style) -> None:
    """Thin outlines of the guess cylinder and the target ring drawn over everything, so a
    ghost arm in front never hides which block is marked (holograms are not occluded)."""
    if target_id not in (None, ""):
        pos, _ = world.object_pose(target_id)
        r = world.geometry_of(target_id).footprint_radius + RING_GAP + RING_WIDTH
        draw_polyline(img, cam, _circle(pos, r, RING_LIFT), style.ring_rgb, 1)
    if guess_id not in (None, ""):
        pos, _ = world.object_pose(guess_id)
        geo = world.geometry_of(guess_id)
        r = geo.footprint_radius + CYLINDER_GAP
        height = geo.height + catalog.STUD_HEIGHT + CYLINDER_EXTRA_HEIGHT
        for z in (0.0, height):
            draw_polyline(img, cam, _circle(pos, r, z), style.guess_rgb, 1)
        d = np.asarray(cam.eye, float)[:2] - pos[:2]
        if np.linalg.norm(d) > r:
            side = np.array([-d[1], d[0]]) / np.linalg.norm(d) * r
            for sgn in (-1.0, 1.0):
                x, y = pos[:2] + sgn * side
                draw_polyline(img, cam, np.array([[x, y, 0.0], [x, y, height]]), style.guess_rgb, 1)


def _text(img, s: str, org, scale: float, rgb=(255, 255, 255), thick: int = 1) -> None:
    x, y = int(org[0]), int(org[1])
    # A dark outline from offset copies (a thicker stroke would also advance wider in OpenCV).
    for dx, dy in ((-1, -1), (1, -1), (-1, 1), (1, 1)):
        cv2.putText(img, s, (x + dx, y + dy), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), thick, cv2.LINE_AA)
    cv2.putText(img, s, (int(org[0]), int(org[1])), cv2.FONT_HERSHEY_SIMPLEX, scale, tuple(rgb), thick,
                cv2.LINE_AA)


def _panel(img, x0, y0, x1, y1, alpha: float = 0.55) -> None:
    x0, y0 = max(0, int(x0)), max(0, int(y0))
    x1, y1 = min(img.shape[1], int(x1)), min(img.shape[0], int(y1))
    if x1 > x0 and y1 > y0:
        roi = img[y0:y1, x0:x1]
        roi[:] = (roi * (1.0 - alpha)).astype(np.uint8)


def _describe(world, oid: str) -> str:
    row = world.objects.get(oid, {})
    return " ".join(str(row.get(k, "")) for k in ("colour", "size", "shape")).strip()


def draw_overlays(img, world, cam: Camera, *, guess_id, target_id, beliefs, speech_text, has_plan, style,
                   caption: str = "") -> None:
    w, h = cam.width, cam.height
    s = w / 640.0
    fs = 0.45 * s
    line = int(round(18 * s))
    # Belief bars, top left.
    if beliefs:
        top = sorted(beliefs.items(), key=lambda kv: (-kv[1], kv[0]))[: style.n_bars]
        bar_w = int(120 * s)
        x0, y0 = int(8 * s), int(8 * s)
        _panel(img, x0 - 4, y0 - 4, x0 + bar_w + int(190 * s), y0 + line * (len(top) + 1) + 4)
        _text(img, "robot's belief", (x0, y0 + line - 5 * s), fs)
        for i, (oid, prob) in enumerate(top):
            y = y0 + line * (i + 1)
            prob = float(np.clip(prob, 0.0, 1.0))
            rgb = style.ring_rgb if oid == target_id else style.guess_rgb if oid == guess_id else (170, 170, 170)
            cv2.rectangle(img, (x0, y + 3), (x0 + bar_w, y + line - 3), (60, 60, 60), -1)
            cv2.rectangle(img, (x0, y + 3), (x0 + int(round(bar_w * prob)), y + line - 3), rgb, -1)
            tx = x0 + int(round(bar_w * style.decision_threshold))
            cv2.line(img, (tx, y + 1), (tx, y + line - 1), (255, 60, 60), 1)
            _text(img, f"{prob:4.2f} {oid} {_describe(world, oid)}", (x0 + bar_w + 6 * s, y + line - 5 * s), fs, rgb)
    # Legend, top right.
    entries = [(style.ring_rgb, "block to request")] if target_id else []
    if guess_id:
        entries.append((style.guess_rgb, "robot's guess"))
    if has_plan:
        entries.append((style.ghost_rgb, "planned motion"))
    if entries:
        lw = int(150 * s)
        x0, y0 = w - lw - int(8 * s), int(8 * s)
        _panel(img, x0 - 4, y0 - 4, w - int(4 * s), y0 + line * len(entries) + 4)
        for i, (rgb, label) in enumerate(entries):
            y = y0 + line * i
            cv2.rectangle(img, (x0, y + 4), (x0 + int(12 * s), y + line - 4), tuple(rgb), -1)
            _text(img, label, (x0 + int(18 * s), y + line - 5 * s), fs)
    # Speech hypothesis, bottom centre (as in the wizard's interface).
    if speech_text:
        lines = textwrap.wrap(speech_text, width=max(10, int(48 * s))) or [speech_text]
        lines = lines[-2:]
        sizes = [cv2.getTextSize(t, cv2.FONT_HERSHEY_SIMPLEX, 0.6 * s, 1)[0] for t in lines]
        bw = max(sz[0] for sz in sizes)
        y_bottom = h - int(10 * s)
        lh = int(24 * s)
        _panel(img, (w - bw) // 2 - 8, y_bottom - lh * len(lines) - 4, (w + bw) // 2 + 8, y_bottom + 6)
        for i, t in enumerate(lines):
            _text(img, t, ((w - sizes[i][0]) // 2, y_bottom - lh * (len(lines) - 1 - i)), 0.6 * s)
    if caption:
        _text(img, caption, (int(8 * s), h - int(10 * s)), fs)


def scene_image(stage: _Stage, cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    rgb, depth, seg = stage.capture(stage.scene, cam)
    img = _backdrop(stage, cam)
    hit = seg >= 0
    img[hit] = rgb[hit]
    return img, depth


def render_preview(world, *, guess_id: str | None, target_id: str | None, plan=None,
                   beliefs: Mapping[str, float] | None = None, speech_text: str = "", head_pose=None,
                   camera="first_person", size: Sequence[int] = DEFAULT_SIZE, n_ghosts: int = 4,
                   renderer: str = "tiny", style: Style = DEFAULT_STYLE, show_path: bool = True,
                   show_overlays: bool = True) -> np.ndarray:
    """The mixed-reality preview of a decision as an RGB image ``(H, W, 3) uint8``.

    guess_id / target_id : objects to mark with the white cylinder / orange ring (None: no marker).
    plan : a planned pick (``waypoints (K, 7)``, ``times (K,)``, optionally ``ee_path (K, 3)``);
        drawn as ``n_ghosts`` ghost arms along the path and the end-effector path as a line.
    beliefs : object id -> probability; the top ``style.n_bars`` are drawn as bars.
    speech_text : the current speech hypothesis.
    head_pose : ``(xyz, roll, pitch, yaw)`` of the participant's head (dataset convention);
        the first-person camera's pose, and drawn in the overview.
    camera : "first_person", "overview" or a :class:`Camera`.
    renderer : "tiny" (PyBullet's TinyRenderer), "egl" or "auto" (see :func:`resolve_renderer`).

    The world is not changed: its arm and blocks stay where they were.
    """
    for name, oid in (("guess_id", guess_id), ("target_id", target_id)):
        if oid not in (None, ""):
            world.body_of(oid)  # KeyError naming the unknown id
    if n_ghosts < 0:
        raise ValueError(f"n_ghosts must be >= 0, got {n_ghosts}")
    cam = make_camera(camera, head_pose=head_pose, size=size)
    stage = stage_of(world, renderer)
    world._preview_cache["last_camera"] = cam
    img, depth = scene_image(stage, cam)

    stage.park_all()
    place_markers(stage, world, guess_id, target_id, style)
    ee = None
    if plan is not None:
        q, _ = plan_arrays(plan)
        ee = plan_ee_path(stage, plan, q)
        ghosts = configurations_along(plan, path_fractions(n_ghosts), ee)
        lo, hi = style.ghost_alpha
        for k, qk in enumerate(ghosts):
            body = stage.ghost(k)
            for j, v in zip(stage.arm_joints, qk):
                p.resetJointState(body, j, float(v), 0.0, physicsClientId=stage.virtual)
            stage.place(body, stage.base[0], stage.base[1],
                        alpha=lo + (hi - lo) * (k / max(1, len(ghosts) - 1)))
    hit = None
    if head_pose is not None and not is_first_person(camera):
        hit = place_head(stage, head_pose, style)
    blend_layer(img, depth, virtual_layer(stage, cam))
    if hit is not None:
        draw_polyline(img, cam, np.array([check_head_pose(head_pose)[0], hit]), style.head_ray_rgb, 1)
    if head_pose is not None and not is_first_person(camera):
        draw_head_outline(img, cam, head_pose, style)
    if ee is not None and show_path:
        draw_polyline(img, cam, ee, style.path_rgb, style.path_thickness)
    draw_marker_outlines(img, cam, world, guess_id, target_id, style)
    if show_overlays:
        draw_overlays(img, world, cam, guess_id=guess_id, target_id=target_id, beliefs=beliefs,
                       speech_text=speech_text, has_plan=plan is not None, style=style)
    return img


def is_first_person(camera) -> bool:
    return isinstance(camera, str) and camera == "first_person"


def save_png(path, image: np.ndarray) -> Path:
    """Writes an RGB image as PNG (creating the folder); returns the path."""
    path = Path(path)
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"save_png: expected an (H, W, 3) uint8 RGB image, got {image.shape} {image.dtype}")
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
        raise OSError(f"save_png: could not write {path}")
    return path


def load_png(path) -> np.ndarray:
    """Reads a PNG written by :func:`save_png` back as RGB."""
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise OSError(f"load_png: could not read {path}")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    """Peak signal-to-noise ratio (dB) of two uint8 images of the same shape."""
    if a.shape != b.shape:
        raise ValueError(f"psnr: shapes differ {a.shape} vs {b.shape}")
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return math.inf if mse == 0.0 else 10.0 * math.log10(255.0**2 / mse)
