"""Top-down grasps of a block: fingers close across the block's width (its local y)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from planner.world import World

FINGERTIP_BELOW_GRASP = 0.011  # fingertips reach this far below the grasp point (m)
TABLE_CLEARANCE = 0.006  # least gap between fingertips and the table top at the grasp (m)
APPROACH_DISTANCE = 0.10  # straight-line approach/retreat length above the grasp (m)
# Shoulder-to-wrist reach of the Panda (upper arm and forearm with their 0.0825 m
# offsets, plus the 0.088 m flange offset); the wrist centre of a top-down grasp
# sits WRIST_ABOVE_GRASP above the grasp point.
ARM_REACH = math.hypot(0.316, 0.0825) + math.hypot(0.384, 0.0825) + 0.088
SHOULDER_HEIGHT = 0.333
WRIST_ABOVE_GRASP = 0.107 + 0.105


@dataclass(frozen=True)
class Grasp:
    """A top-down grasp: grasp-point position, hand orientation (x, y, z, w) and yaw of the closing axis."""

    position: np.ndarray
    orientation: np.ndarray
    yaw: float

    def pregrasp(self, distance: float = APPROACH_DISTANCE) -> np.ndarray:
        return self.position + np.array([0.0, 0.0, distance])


def hand_orientation(yaw: float) -> np.ndarray:
    """Quaternion of a hand pointing down (z = -world z) whose fingers close along (-sin yaw, cos yaw, 0)."""
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.column_stack([[-c, -s, 0.0], [-s, c, 0.0], [0.0, 0.0, -1.0]])
    return Rotation.from_matrix(R).as_quat()


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def natural_yaw(world: World, xy) -> float:
    """Closing-axis yaw the hand has when joint 1 turns toward ``xy`` from the ready pose."""
    bx, by = world.robot_base_xy
    return math.atan2(-(xy[1] - by), bx - xy[0])


def grasp_height(world: World, object_id: str) -> float:
    pos, _ = world.object_pose(object_id)
    bottom = pos[2] - 0.5 * world.geometry_of(object_id).height
    return max(float(pos[2]), bottom + FINGERTIP_BELOW_GRASP + TABLE_CLEARANCE)


def reachable(world: World, position) -> bool:
    """Whether a top-down grasp at ``position`` is within the arm's reach (a necessary condition)."""
    bx, by = world.robot_base_xy
    wrist = np.asarray(position, dtype=float) + np.array([0.0, 0.0, WRIST_ABOVE_GRASP])
    return bool(np.linalg.norm(wrist - np.array([bx, by, SHOULDER_HEIGHT])) <= ARM_REACH)


def top_down_grasps(world: World, object_id: str) -> list[Grasp]:
    """Candidate grasps of a block, best first.

    Boxes are gripped across their width: yaw and yaw + pi, the one needing
    the least wrist turn first.  Round bricks are symmetric: the wrist's
    natural yaw, then a quarter turn either way.
    """
    pos, yaw = world.object_pose(object_id)
    shape = world.objects[str(object_id)]["shape"]
    position = np.array([pos[0], pos[1], grasp_height(world, object_id)])
    nat = natural_yaw(world, pos[:2])
    if shape == "cylinder":
        yaws = [nat, nat + math.pi / 2, nat - math.pi / 2]
    else:
        yaws = sorted((yaw, yaw + math.pi), key=lambda a: abs(_wrap(a - nat)))
    return [Grasp(position, hand_orientation(_wrap(a)), _wrap(a)) for a in yaws]
