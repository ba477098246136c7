"""The dataset's head-orientation convention, in one place (spec "Frames and units").

Head orientation is intrinsic yaw (about z), then pitch (about the new y), then
roll (about the new x) of a head frame whose x axis is the facing direction:
``Rotation.from_euler("ZYX", [yaw, pitch, roll])``.  Its first column is the
facing ray (cos p cos y, cos p sin y, -sin p); a finger direction given as
(pitch, yaw) uses the same ray.  Calibration, the simulated people and the
preview cameras all take their rays and frames from here.
"""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from scipy.spatial.transform import Rotation

HEAD_POSE_COLUMNS = ("head_x", "head_y", "head_z", "head_roll", "head_pitch", "head_yaw")


def head_rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """3x3 head frame in the table frame; columns: facing (x), left (y), up (z)."""
    return Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()


def ray_direction(pitch, yaw) -> np.ndarray:
    """Unit ray (..., 3) of a pitch (down positive) and yaw (toward +y positive):
    (cos p cos y, cos p sin y, -sin p), the first column of :func:`head_rotation`
    written out so that it vectorises over millions of rows.  Roll turns the
    head about this ray and does not move it."""
    pitch = np.asarray(pitch, dtype=float)
    yaw = np.asarray(yaw, dtype=float)
    return np.stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), -np.sin(pitch)], axis=-1)


def ray_angles(direction) -> tuple[np.ndarray, np.ndarray]:
    """``(pitch, yaw)`` whose :func:`ray_direction` points along ``direction``
    (..., 3; any length): the inverse of :func:`ray_direction`."""
    d = np.asarray(direction, dtype=float)
    return np.arctan2(-d[..., 2], np.hypot(d[..., 0], d[..., 1])), np.arctan2(d[..., 1], d[..., 0])


def check_head_pose(head_pose) -> tuple[np.ndarray, float, float, float]:
    """``(xyz (3,), roll, pitch, yaw)`` as floats; ValueError when malformed or NaN."""
    try:
        xyz, roll, pitch, yaw = head_pose
        xyz = np.asarray(xyz, dtype=float).reshape(3)
        roll, pitch, yaw = float(roll), float(pitch), float(yaw)
    except (TypeError, ValueError):
        raise ValueError(f"head_pose must be (xyz, roll, pitch, yaw); got {head_pose!r}") from None
    if not (np.all(np.isfinite(xyz)) and all(map(math.isfinite, (roll, pitch, yaw)))):
        raise ValueError(f"head_pose has a missing (NaN) value: {head_pose!r} (head tracking lost at that row?)")
    return xyz, roll, pitch, yaw


def head_pose_from_row(row: Mapping) -> tuple[np.ndarray, float, float, float] | None:
    """The checked ``(xyz, roll, pitch, yaw)`` of a datapoints.csv row, or None when
    the head is not tracked at that row (a column empty, NaN or absent)."""
    try:
        x, y, z, roll, pitch, yaw = (float(row[c]) for c in HEAD_POSE_COLUMNS)
        return check_head_pose(((x, y, z), roll, pitch, yaw))
    except (KeyError, TypeError, ValueError):
        return None
