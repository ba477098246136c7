"""The preview's mirror of a World's scene: copies of the blocks, the Panda and the
boxes added with ``World.add_box`` (the table is drawn by backdrop.py) in the
preview's own PyBullet client, moved to match the world before each render.

Rendering so never touches the world's own client beyond reading its poses, and
the clip can move the mirror's arm without moving the world's.
"""
from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pybullet as p
import pybullet_data

from planner import panda
from planner.preview.camera import Camera, box_corners, screen_window
from planner.preview.renderer import capture
from robot_assets import block_path, catalog

PARKED = (0.0, 0.0, 50.0)  # where bodies out of the picture wait, far above the room
IDENTITY = (0.0, 0.0, 0.0, 1.0)


def base_frame(client: int, body: int) -> tuple[tuple, tuple]:
    """Position and orientation of ``body``'s base link frame, its URDF origin, as ``loadURDF``
    takes it.  ``getBasePositionAndOrientation`` gives the base's centre of mass instead: the
    link frame times the base's local inertial frame (the Panda's is 0.05 m up)."""
    com_pos, com_orn = p.getBasePositionAndOrientation(body, physicsClientId=client)
    local_pos, local_orn = p.getDynamicsInfo(body, -1, physicsClientId=client)[3:5]
    return p.multiplyTransforms(com_pos, com_orn, *p.invertTransform(local_pos, local_orn))


def reset_base_frame(client: int, body: int, pos, orn) -> None:
    """Puts ``body``'s base link frame (see :func:`base_frame`) at ``pos, orn``;
    ``resetBasePositionAndOrientation`` would put its centre of mass there."""
    local_pos, local_orn = p.getDynamicsInfo(body, -1, physicsClientId=client)[3:5]
    com_pos, com_orn = p.multiplyTransforms(pos, orn, local_pos, local_orn)
    p.resetBasePositionAndOrientation(body, com_pos, com_orn, physicsClientId=client)


@contextmanager
def parked(client: int, bodies: Sequence[int]) -> Iterator[None]:
    """Moves ``bodies`` out of the picture for the duration of the block, then back where
    they were (the scene and the holograms share one client, and each is rendered alone)."""
    poses = [p.getBasePositionAndOrientation(b, physicsClientId=client) for b in bodies]
    for b in bodies:
        p.resetBasePositionAndOrientation(b, PARKED, IDENTITY, physicsClientId=client)
    try:
        yield
    finally:
        for b, (pos, orn) in zip(bodies, poses):
            p.resetBasePositionAndOrientation(b, pos, orn, physicsClientId=client)


class SceneMirror:
    """Blocks, Panda and obstacle boxes of ``world`` in the PyBullet ``client``; ``base`` is the
    pose of the Panda's base link frame (where the world loaded it)."""

    def __init__(self, world, client: int, renderer: str):
        self.client, self.renderer = client, renderer
        self.base = base_frame(world.client, world.robot)
        self.robot = p.loadURDF(str(Path(pybullet_data.getDataPath()) / panda.URDF), *self.base,
                                useFixedBase=True, physicsClientId=client)
        self.joints = tuple(world.arm_joints) + tuple(world.finger_joints)
        self.arm_joints = tuple(world.arm_joints)
        self.blocks: dict[str, int] = {}
        for oid, row in world.objects.items():
            body = p.loadURDF(str(block_path(row["shape"], row["size"])), useFixedBase=True, physicsClientId=client)
            p.changeVisualShape(body, -1, rgbaColor=catalog.RGBA[row["colour"]], physicsClientId=client)
            self.blocks[oid] = body
        self.obstacles: dict[int, int | None] = {}  # world body -> mirror body (None: not a box)

    def sync(self, world) -> None:
        """Copies block and obstacle poses and arm and finger angles from ``world``."""
        wc = world.client
        for oid, body in self.blocks.items():
            pos, orn = p.getBasePositionAndOrientation(world.body_of(oid), physicsClientId=wc)
            p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=self.client)
        states = p.getJointStates(world.robot, self.joints, physicsClientId=wc)
        self.set_robot([s[0] for s in states], joints=self.joints)
        for body in world.obstacles:
            if body not in self.obstacles:
                self.obstacles[body] = self._mirror_box(world, body)
            if self.obstacles[body] is not None:
                pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=wc)
                p.resetBasePositionAndOrientation(self.obstacles[body], pos, orn, physicsClientId=self.client)

    def _mirror_box(self, world, body: int) -> int | None:
        shapes = p.getVisualShapeData(body, physicsClientId=world.client)
        if not shapes or shapes[0][2] != p.GEOM_BOX:
            return None  # only boxes (World.add_box) are mirrored
        vs = p.createVisualShape(p.GEOM_BOX, halfExtents=[0.5 * d for d in shapes[0][3]],
                                 rgbaColor=list(shapes[0][7]), physicsClientId=self.client)
        return p.createMultiBody(0.0, -1, vs, physicsClientId=self.client)

    def scenery(self) -> list[int]:
        """The mirror's bodies that stand still during a clip: the blocks and the mirrored boxes."""
        return [*self.blocks.values(), *(b for b in self.obstacles.values() if b is not None)]

    def bodies(self) -> list[int]:
        """Every body of the mirror: the Panda, the blocks and the mirrored boxes."""
        return [self.robot, *self.scenery()]

    def robot_window(self, cam: Camera, pad: int = 4):
        """Pixel rectangle that contains the robot (from its links' bounding boxes), or None."""
        corners = [box_corners(*p.getAABB(self.robot, link, physicsClientId=self.client))
                   for link in range(-1, p.getNumJoints(self.robot, physicsClientId=self.client))]
        return screen_window(cam, np.concatenate(corners), pad)

    def set_robot(self, q, joints=None) -> None:
        for j, v in zip(joints or self.arm_joints, q):
            p.resetJointState(self.robot, j, float(v), 0.0, physicsClientId=self.client)

    def capture(self, cam: Camera, window=None):
        """RGB, depth buffer and segmentation of the mirror's client (see :func:`renderer.capture`);
        in a :class:`PreviewStage` use its ``capture_scene``, which hides the holograms."""
        return capture(self.client, self.renderer, cam, window)
