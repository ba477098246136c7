"""Top-down grasps of a block: the yaw of the fingers' closing axis and how far they open.

A box (brick or cube) is gripped across its width (its local y) or, where the
gripper spans it, across its length; a round brick at any yaw.  The fingers open
only as far as the block needs plus a margin, so that they fit between tight
neighbours.  Each candidate is measured in the table plane against the other
blocks' footprints (the fingertips reach below every block's top and the hand
stays above them): its fingers' clearance orders the candidates, and a candidate
whose fingertips alone overlap a neighbour is marked as blocked by it.  The
planner's collision checks of the whole arm decide on the rest.
"""
from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from planner import panda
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
# A finger's collision mesh (pybullet_data's franka_panda/meshes/collision/finger.obj,
# whose convex hull PyBullet checks) seen from above, from its inner face outward
# along the closing axis: 0.0264 m deep and 0.021 m wide where it joins the hand,
# tapering to 0.014 m by 0.017 m at the tip, which hangs 3-7 mm below the grasp
# point: lower than every block's top (0.036 m at least) when the hand grasps a block.
FINGER_DEPTH, FINGER_HALF_WIDTH = 0.0264, 0.0105
FINGERTIP_DEPTH, FINGERTIP_HALF_WIDTH = 0.014, 0.0085
# Gaps (m) between each open finger and the block's side: the roomy one first, the
# tight one where a neighbour leaves no room for it.
FINGER_MARGINS = (0.008, 0.003)
MIN_FINGER_MARGIN = 0.003  # the least gap: a side wider than 0.08 m - 2 x this is not gripped
# PyBullet reports contact a little before shapes touch (its collision margins): a
# gap in the table plane below this counts as "may touch".
CONTACT_SLACK = 0.001


@dataclass(frozen=True)
class GraspConfig:
    """Which top-down grasps :func:`top_down_grasps` offers.

    round_yaw_step : spacing (rad) of the closing-axis yaws tried on a round brick
        (a whole turn at this step; pi / 2 gives the four quarter turns).
    both_axes : also grip a box across its length where the gripper spans it
        (small bricks and cubes; a large brick is 0.096 m long).
    finger_margins : gaps (m) between each open finger and the block's side, in
        order of preference; None opens the fingers fully (0.04 m each), as the
        planner did before.
    """

    round_yaw_step: float = math.pi / 36
    both_axes: bool = True
    finger_margins: tuple[float | None, ...] = FINGER_MARGINS

    def __post_init__(self):
        if not 0.0 < self.round_yaw_step <= 2 * math.pi:
            raise ValueError(f"GraspConfig.round_yaw_step must be in (0, 2 pi], got {self.round_yaw_step!r}")
        if not self.finger_margins:
            raise ValueError("GraspConfig.finger_margins must name at least one margin (None: open fully)")
        for m in self.finger_margins:
            if m is not None and not MIN_FINGER_MARGIN <= m <= panda.FINGER_OPEN:
                raise ValueError(f"GraspConfig.finger_margins must be in [{MIN_FINGER_MARGIN}, {panda.FINGER_OPEN}]"
                                 f" m or None (open fully), got {m!r}")


@dataclass(frozen=True)
class Grasp:
    """A top-down grasp of a block.

    position : the grasp point (3,); orientation : the hand's quaternion (x, y, z, w);
    yaw : of the closing axis; opening : of each finger (m); span : the block's
    extent across the closing axis (m); clearance : least gap (m, capped) in the
    table plane between the open fingers and the other blocks (0: they may touch);
    blocked_by : the neighbour the fingertips alone overlap on the way down (the
    grasp is impossible), or None.
    """

    position: np.ndarray
    orientation: np.ndarray
    yaw: float
    opening: float = panda.FINGER_OPEN
    span: float = 0.0
    clearance: float = math.inf
    blocked_by: str | None = None

    def pregrasp(self, distance: float = APPROACH_DISTANCE) -> np.ndarray:
        return self.position + np.array([0.0, 0.0, distance])


def hand_orientations(yaws) -> np.ndarray:
    """Quaternions (K, 4) of a hand pointing down (z = -world z) whose fingers close along
    (-sin yaw, cos yaw, 0), one per yaw."""
    c, s = np.cos(np.asarray(yaws, float)), np.sin(np.asarray(yaws, float))
    z, one = np.zeros_like(c), np.ones_like(c)
    R = np.stack([np.stack([-c, -s, z], -1), np.stack([-s, c, z], -1), np.stack([z, z, -one], -1)], -1)
    return Rotation.from_matrix(R).as_quat()


def hand_orientation(yaw: float) -> np.ndarray:
    """Quaternion of a hand pointing down (z = -world z) whose fingers close along (-sin yaw, cos yaw, 0)."""
    return hand_orientations([yaw])[0]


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


def finger_opening(span: float, margin: float | None) -> float | None:
    """Opening of each finger (m) for a block ``span`` wide across the closing axis:
    half the span plus ``margin`` (None: fully open), at most the gripper's; None when
    the gripper cannot span the block with MIN_FINGER_MARGIN to spare."""
    if 0.5 * span + MIN_FINGER_MARGIN > panda.FINGER_OPEN + 1e-12:
        return None
    return panda.FINGER_OPEN if margin is None else min(panda.FINGER_OPEN, 0.5 * span + margin)


def _closing_axes(world: World, object_id: str, config: GraspConfig) -> list[tuple[float, float, int]]:
    """(yaw of the closing axis, span across it, preference rank) of every candidate axis."""
    pos, yaw = world.object_pose(object_id)
    geo = world.geometry_of(object_id)
    if geo.shape == "cylinder":  # from the arm's natural yaw: no wrist turn first
        n = max(1, round(2 * math.pi / config.round_yaw_step))
        nat = natural_yaw(world, pos[:2])
        return [(nat + k * 2 * math.pi / n, geo.width, 0) for k in range(n)]
    axes = [(yaw, geo.width, 0), (yaw + math.pi, geo.width, 0)]
    if config.both_axes:
        # Across the length only after the width (a brick's narrow side holds it best).
        rank = 0 if geo.length == geo.width else 1
        axes += [(yaw + math.pi / 2, geo.length, rank), (yaw - math.pi / 2, geo.length, rank)]
    return axes


# -- the fingers against the neighbours, in the table plane --------------------------------
def _rectangle(centre, yaw: float, half_x: float, half_y: float) -> np.ndarray:
    """(4, 2) corners of a rectangle whose local x axis points along ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * (half_x, half_y)
    return local @ np.array([[c, s], [-s, c]]) + np.asarray(centre, float)[:2]


def _point_to_convex(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distances (K,) from points (K, 2) to a convex polygon (either winding; 0 inside)."""
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    rel = points[:, None, :] - a[None]
    t = np.clip((rel * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    d = np.linalg.norm(rel - t[..., None] * ab, axis=-1).min(axis=1)
    cross = ab[None, :, 0] * rel[..., 1] - ab[None, :, 1] * rel[..., 0]
    inside = np.all(cross >= 0, axis=1) | np.all(cross <= 0, axis=1)
    return np.where(inside, 0.0, d)


def _overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test of two convex polygons."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for n in np.column_stack([-edges[:, 1], edges[:, 0]]):
            pa, pb = a @ n, b @ n
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


@dataclass(frozen=True)
class Footprint:
    """A block's outline in the table plane: a circle (round brick, ``corners`` None)
    or the rectangle (4, 2) of its collision box; ``radius`` bounds it around ``centre``."""

    object_id: str
    centre: np.ndarray
    radius: float
    corners: np.ndarray | None = None


def footprint_of(world: World, object_id: str) -> Footprint:
    pos, yaw = world.object_pose(object_id)
    geo = world.geometry_of(object_id)
    if geo.shape == "cylinder":
        return Footprint(str(object_id), pos[:2], 0.5 * geo.width)
    return Footprint(str(object_id), pos[:2], geo.footprint_radius,
                     _rectangle(pos, yaw, 0.5 * geo.length, 0.5 * geo.width))


def footprint_distance(rect: np.ndarray, other: Footprint) -> float:
    """Gap (m) in the table plane between a rectangle (4, 2) and a footprint; 0 when they overlap."""
    if other.corners is None:
        return max(0.0, float(_point_to_convex(other.centre[None], rect)[0]) - other.radius)
    if _overlap(rect, other.corners):
        return 0.0
    return float(min(_point_to_convex(rect, other.corners).min(), _point_to_convex(other.corners, rect).min()))


def finger_rectangles(grasp: Grasp, depth: float = FINGER_DEPTH, half_width: float = FINGER_HALF_WIDTH):
    """Footprints (4, 2) of the two open fingers of ``grasp`` (each ``depth`` deep from
    its inner face, ``2 * half_width`` wide): what they sweep on the way down."""
    u = np.array([-math.sin(grasp.yaw), math.cos(grasp.yaw)])  # the closing axis
    mid = grasp.opening + 0.5 * depth
    return [_rectangle(grasp.position[:2] + side * mid * u, grasp.yaw + math.pi / 2, 0.5 * depth, half_width)
            for side in (1.0, -1.0)]


def finger_clearance(grasp: Grasp, neighbours: list[Footprint], *, depth: float = FINGER_DEPTH,
                     half_width: float = FINGER_HALF_WIDTH, horizon: float = 0.02) -> tuple[float, str | None]:
    """Least gap (m) in the table plane between the open fingers of ``grasp`` (see
    :func:`finger_rectangles`) and the ``neighbours``, capped at ``horizon`` (farther
    ones are not measured), and the neighbour at that gap (None: all beyond the horizon)."""
    best, who = horizon, None
    if not neighbours:
        return best, who
    centres = np.array([nb.centre for nb in neighbours])
    bound = np.array([nb.radius for nb in neighbours]) + math.hypot(0.5 * depth, half_width)
    for rect in finger_rectangles(grasp, depth, half_width):
        lower = np.linalg.norm(centres - rect.mean(axis=0), axis=1) - bound  # no gap is smaller
        for i in np.flatnonzero(lower < best):
            d = footprint_distance(rect, neighbours[i])
            if d < best:
                best, who = d, neighbours[i].object_id
    return best, who


def _measured(grasp: Grasp, neighbours: list[Footprint]) -> Grasp:
    """``grasp`` with its clearance and, where the fingertips overlap a neighbour, its blocker."""
    clear, _ = finger_clearance(grasp, neighbours)
    blocker = None
    if clear <= 0.0:
        tip, who = finger_clearance(grasp, neighbours, depth=FINGERTIP_DEPTH, half_width=FINGERTIP_HALF_WIDTH)
        blocker = who if tip <= 0.0 else None
    return Grasp(grasp.position, grasp.orientation, grasp.yaw, grasp.opening, grasp.span, clear, blocker)


def grasp_candidates(world: World, object_id: str, config: GraspConfig = GraspConfig()) -> Iterator[Grasp]:
    """The grasps of :func:`top_down_grasps`, in its order, measured only as far as
    they are consumed: a grasp that clears its neighbours is yielded as soon as it
    is measured, the others once those are exhausted."""
    pos, _ = world.object_pose(object_id)
    position = np.array([pos[0], pos[1], grasp_height(world, object_id)])
    nat = natural_yaw(world, pos[:2])
    axes = _closing_axes(world, object_id, config)
    orientations = hand_orientations([_wrap(a) for a, _, _ in axes])
    preferred = []
    for (a, span, rank), orn in zip(axes, orientations):
        tried = set()
        for m, margin in enumerate(config.finger_margins):
            opening = finger_opening(span, margin)
            if opening is None or opening in tried:
                continue  # a side too wide, or an opening this axis already has
            tried.add(opening)
            preferred.append(((m, rank, abs(_wrap(a - nat))), Grasp(position, orn, _wrap(a), opening, span)))
    preferred.sort(key=lambda item: item[0])
    neighbours = [footprint_of(world, o) for o in world.object_ids if o != str(object_id)]
    may_touch, blocked = [], []
    for _, g in preferred:
        g = _measured(g, neighbours)
        if g.blocked_by is not None:
            blocked.append(g)
        elif g.clearance <= CONTACT_SLACK:
            may_touch.append(g)
        else:
            yield g
    yield from may_touch
    yield from blocked


def top_down_grasps(world: World, object_id: str, config: GraspConfig = GraspConfig()) -> list[Grasp]:
    """Candidate grasps of a block, best first, each measured against the other blocks.

    Boxes: across the width at yaw and yaw + pi, then (``both_axes``) across the
    length where the gripper spans it; round bricks: a whole turn of closing-axis
    yaws at ``round_yaw_step`` from the arm's natural yaw.  Each axis opens its
    fingers by each of ``finger_margins`` beyond the block's side.  Order: the
    grasps whose fingers clear every neighbour in the table plane by more than
    CONTACT_SLACK, by preference (the roomier margin, the narrow side, the least
    wrist turn from the arm's natural yaw); then those that may touch one (the
    fingers' footprints are conservative boxes), in the same order; last those
    whose fingertips overlap a neighbour (``blocked_by``), which the planner does
    not try.
    """
    return list(grasp_candidates(world, object_id, config))
