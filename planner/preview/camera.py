"""Cameras of the preview and the projection of world points into their images.

A :class:`Camera` is a pinhole in the table frame whose view and projection
matrices (OpenGL lookAt and gluPerspective, computed with numpy) are the ones
handed to PyBullet's ``getCameraImage``, so :func:`project` lands points where
the renderer draws them.  The head frame comes from :mod:`fusion.data.head_pose`
(the dataset's one convention).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fusion.data.head_pose import check_head_pose, head_rotation, ray_angles
from robot_assets import catalog

CAMERAS = ("first_person", "overview")
DEFAULT_SIZE = (640, 480)  # (width, height)
FIRST_PERSON_HFOV_DEG = 60.0  # horizontal; a HoloLens 1 shows holograms in only ~30 deg of it
NEAR, FAR = 0.02, 8.0  # clip planes (m)

# Overview camera: above the participant's right, looking over the table at the
# robot (the wizard's interface showed the table, the participant and the robot).
OVERVIEW_EYE = (-1.05, -1.0, 1.2)
OVERVIEW_TARGET = (0.05, 0.05, 0.12)
OVERVIEW_FOV_Y_DEG = 48.0

# The 8 corners of a unit box as 0/1 per axis (x from bit 2, y from bit 1, z from bit 0).
BOX_CORNER_BITS = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)], dtype=float)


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

    @property
    def full_window(self) -> tuple[int, int, int, int]:
        """The whole image as a pixel rectangle ``(u0, v0, u1, v1)``."""
        return 0, 0, self.width, self.height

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


def is_first_person(camera) -> bool:
    """Whether ``camera`` names the headset's own view (which does not show the head)."""
    return isinstance(camera, str) and camera == "first_person"


def project(camera: Camera, points_xyz, *, return_depth: bool = False):
    """Pixel coordinates ``(N, 2)`` (u right, v down; pixel centres at +0.5) of
    world points, from the camera's view and projection matrices.

    Points behind the camera come out NaN.  With ``return_depth`` also returns
    their distance along the viewing axis (m).
    """
    if not isinstance(camera, Camera):
        raise TypeError(f"project: camera must be a Camera (make_camera(...) gives the one a render uses), "
                        f"got {type(camera).__name__}")
    pts = np.atleast_2d(np.asarray(points_xyz, dtype=float))
    if pts.shape[-1] != 3:
        raise ValueError(f"project: points must have 3 coordinates, got shape {pts.shape}")
    hom = np.c_[pts, np.ones(len(pts))]
    eye_space = hom @ camera.view_matrix().T
    clip = eye_space @ camera.projection_matrix().T
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc = clip[:, :2] / clip[:, 3:4]
    uv = np.c_[(ndc[:, 0] + 1.0) * 0.5 * camera.width, (1.0 - ndc[:, 1]) * 0.5 * camera.height]
    depth = -eye_space[:, 2]
    uv[depth <= 0.0] = np.nan
    return (uv, depth) if return_depth else uv


def box_corners(lo, hi) -> np.ndarray:
    """The 8 corners ``(8, 3)`` of the axis-aligned box from ``lo`` to ``hi``."""
    lo = np.asarray(lo, float)
    return lo + BOX_CORNER_BITS * (np.asarray(hi, float) - lo)


def screen_window(camera: Camera, points_xyz, pad: int):
    """The pixel rectangle ``(u0, v0, u1, v1)`` that holds the projections of
    ``points_xyz`` (padded by ``pad`` px, clamped to the image); the whole image
    when a point is behind the camera or there are none; None when the
    rectangle is out of view (under 2 px wide or high)."""
    uv = project(camera, points_xyz) if len(points_xyz) else np.zeros((0, 2))
    if len(uv) == 0 or not np.all(np.isfinite(uv)):
        return camera.full_window
    u0, v0 = np.maximum(np.floor(uv.min(axis=0)).astype(int) - pad, 0)
    u1, v1 = np.minimum(np.ceil(uv.max(axis=0)).astype(int) + pad, [camera.width, camera.height])
    return None if (u1 - u0 < 2 or v1 - v0 < 2) else (int(u0), int(v0), int(u1), int(v1))
