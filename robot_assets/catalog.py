"""The block vocabulary shared by the simulator, the planner and the renderer.

Geometry is in metres.  Blocks are Lego-like: ``brick`` is a 2x4 brick, ``cube``
a 2x2 brick, ``cylinder`` a round brick.  Every size is graspable across its
narrow side by the Panda gripper (opening at most 0.08 m).
"""
from __future__ import annotations

from dataclasses import dataclass

COLOURS: tuple[str, ...] = ("red", "blue", "green", "yellow")
SHAPES: tuple[str, ...] = ("brick", "cube", "cylinder")
SIZES: tuple[str, ...] = ("small", "large")

# RGBA used when rendering each colour (orange and white are reserved for the
# mixed-reality markers: the instructed target ring and the robot's guess).
RGBA: dict[str, tuple[float, float, float, float]] = {
    "red": (0.85, 0.10, 0.10, 1.0),
    "blue": (0.10, 0.25, 0.85, 1.0),
    "green": (0.10, 0.65, 0.20, 1.0),
    "yellow": (0.95, 0.85, 0.10, 1.0),
}

# Footprint (length along the block's own x, width along its y) and body height
# without studs, per shape and size.
_DIMS: dict[tuple[str, str], tuple[float, float, float]] = {
    ("brick", "small"): (0.064, 0.032, 0.030),
    ("brick", "large"): (0.096, 0.048, 0.040),
    ("cube", "small"): (0.032, 0.032, 0.030),
    ("cube", "large"): (0.048, 0.048, 0.040),
    ("cylinder", "small"): (0.032, 0.032, 0.030),
    ("cylinder", "large"): (0.048, 0.048, 0.040),
}
STUD_HEIGHT = 0.006


@dataclass(frozen=True)
class BlockGeometry:
    shape: str
    size: str
    length: float  # along the block's local x
    width: float  # along the block's local y (the grasp axis)
    height: float  # body height, studs excluded

    @property
    def footprint_radius(self) -> float:
        """Radius of the circle that contains the footprint (for spacing)."""
        return 0.5 * (self.length**2 + self.width**2) ** 0.5


def geometry(shape: str, size: str) -> BlockGeometry:
    """Geometry of a block; raises ValueError for a shape or size not in the catalogue."""
    if shape not in SHAPES:
        raise ValueError(f"unknown block shape {shape!r}; known: {', '.join(SHAPES)}")
    if size not in SIZES:
        raise ValueError(f"unknown block size {size!r}; known: {', '.join(SIZES)}")
    length, width, height = _DIMS[(shape, size)]
    return BlockGeometry(shape, size, length, width, height)


def centre_height(shape: str, size: str) -> float:
    """z of a block's centre when it rests on the table (the spec's objects.csv z)."""
    return 0.5 * geometry(shape, size).height


# Table and workspace in the table frame (origin: centre of the table top, +x to
# the robot, +y to the participant's left).  The simulator places blocks inside
# WORKSPACE; the planner guarantees that region is reachable.
TABLE_SIZE = (1.0, 1.4)  # x extent, y extent
TABLE_HEIGHT = 0.75  # table top above the floor
ROBOT_BASE_XY = (0.48, 0.0)  # Panda base on the table top, robot's side (0.42 left the near grid cells, 0.26 m from the base, reachable only with the elbow folded to its limit)
# Blocks sit on a jittered 4x4 grid (x pitch 0.12 m, y pitch 0.16 m) with their
# long axis near +x, so the gripper closes along y with at least 0.1 m clearance.
WORKSPACE_X = (-0.20, 0.20)
WORKSPACE_Y = (-0.26, 0.26)
PARTICIPANT_HEAD = (-0.72, 0.0, 0.42)  # nominal head centre of a seated participant
HANDOVER_ZONE_XY = (-0.05, 0.42)  # centre of the handover zone, near the participant
HANDOVER_ZONE_RADIUS = 0.08
