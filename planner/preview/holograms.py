"""The virtual content (markers and ghost arms) in the preview's client.

The TinyRenderer ignores alpha, so the holograms are rendered apart from the
scene (the stage hides the mirror's bodies meanwhile) and composited
semi-transparently over it (compose.py).  Bodies are created on first use and
kept: each render parks them all, then places and gives an opacity to those it
shows.
"""
from __future__ import annotations

import numpy as np
import pybullet as p

from planner.preview.camera import Camera, box_corners
from planner.preview.generated_assets import GeneratedAssets
from planner.preview.mirror import IDENTITY, PARKED, reset_base_frame
from planner.preview.renderer import capture


class Holograms:
    """Virtual bodies in the PyBullet ``client``; ``base`` is the pose of the robot's base link
    frame, where the ghosts stand."""

    def __init__(self, client: int, renderer: str, assets: GeneratedAssets, base, arm_joints, grasp_link: int):
        self.client, self.renderer, self.assets = client, renderer, assets
        self.base = base
        self.arm_joints = tuple(arm_joints)
        self.grasp_link = grasp_link
        self.ghosts: list[int] = []
        self.ghost_rgb: list[tuple] = []  # each ghost's current tint
        self.markers: dict[tuple, int] = {}
        self.alpha_of: dict[int, float] = {}  # shown body -> opacity in the current frame
        self.extent_of: dict[int, tuple | None] = {}

    def ghost(self, k: int, rgb=None) -> int:
        """The ``k``-th ghost Panda, tinted ``rgb`` (0-255; None: as it is)."""
        while len(self.ghosts) <= k:
            self.ghosts.append(p.loadURDF(str(self.assets.ghost_urdf()), *self.base, useFixedBase=True,
                                          physicsClientId=self.client))
            self.ghost_rgb.append(None)
        body = self.ghosts[k]
        if rgb is not None and self.ghost_rgb[k] != tuple(rgb):
            for link in range(-1, p.getNumJoints(body, physicsClientId=self.client)):
                p.changeVisualShape(body, link, rgbaColor=[*(np.array(rgb) / 255.0), 1.0],
                                    physicsClientId=self.client)
            self.ghost_rgb[k] = tuple(rgb)
        return body

    def set_joints(self, body: int, q) -> None:
        for j, v in zip(self.arm_joints, q):
            p.resetJointState(body, j, float(v), 0.0, physicsClientId=self.client)

    def marker(self, kind: str, key, make_visual) -> int:
        """The marker body ``(kind, key)``, created from ``make_visual(client)`` (a visual shape id) once."""
        if (kind, key) not in self.markers:
            self.markers[(kind, key)] = p.createMultiBody(0.0, -1, make_visual(self.client), basePosition=PARKED,
                                                          physicsClientId=self.client)
        return self.markers[(kind, key)]

    def bodies(self) -> list[int]:
        """Every hologram body made so far, shown or parked."""
        return [*self.ghosts, *self.markers.values()]

    def park_all(self) -> None:
        for body in self.bodies():
            p.resetBasePositionAndOrientation(body, PARKED, IDENTITY, physicsClientId=self.client)
        self.alpha_of = {}
        self.extent_of = {}

    def place(self, body: int, pos, orn=IDENTITY, alpha: float = 1.0, radius: float | None = None) -> None:
        """Shows a body, its base link frame at ``pos, orn``; ``radius`` bounds a marker's extent
        around ``pos`` (None: the body's links' bounding boxes, exact for the ghosts whose visuals
        are their collision meshes)."""
        reset_base_frame(self.client, body, [float(v) for v in pos], orn)
        self.alpha_of[body] = float(alpha)
        self.extent_of[body] = None if radius is None else (np.asarray(pos, float), float(radius))

    def extent_points(self) -> np.ndarray:
        """Corners of boxes that contain all shown bodies (world frame)."""
        boxes = []
        for body in self.alpha_of:
            ext = self.extent_of.get(body)
            if ext is None:
                for link in range(-1, p.getNumJoints(body, physicsClientId=self.client)):
                    lo, hi = p.getAABB(body, link, physicsClientId=self.client)
                    boxes.append((np.asarray(lo), np.asarray(hi)))
            else:
                boxes.append((ext[0] - ext[1], ext[0] + ext[1]))
        return np.concatenate([box_corners(lo, hi) for lo, hi in boxes]) if boxes else np.zeros((0, 3))

    def ee_positions(self, qs: np.ndarray) -> np.ndarray:
        """Grasp-point positions of configurations, by the first ghost's forward kinematics
        at the base, wherever the ghost stood (the world's own client is not touched)."""
        body = self.ghost(0)
        pose = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        reset_base_frame(self.client, body, *self.base)
        out = np.empty((len(qs), 3))
        for k, q in enumerate(qs):
            self.set_joints(body, q)
            out[k] = p.getLinkState(body, self.grasp_link, computeForwardKinematics=True,
                                    physicsClientId=self.client)[4]
        p.resetBasePositionAndOrientation(body, *pose, physicsClientId=self.client)
        return out

    def capture(self, cam: Camera, window=None, scale: float = 1.0):
        """RGB, depth buffer and segmentation of the holograms' client (see :func:`renderer.capture`);
        in a :class:`PreviewStage` use its ``capture_holograms``, which hides the scene."""
        return capture(self.client, self.renderer, cam, window, scale)
