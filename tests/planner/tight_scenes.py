"""Seeded scenes with tight neighbours, beyond the simulator's grid: blocks of random
shape, size and yaw, each placed MIN_CENTRE_DISTANCE..MAX_CENTRE_DISTANCE from a block
already on the table (centre to centre), footprints at least MIN_GAP apart, inside
the simulator's workspace.  The planner must grasp every one of them (planner.grasp)
or say which neighbour is in the way."""
from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pybullet_data

from demo.participants.scene import footprint, separated
from planner.grasp import GraspConfig
from robot_assets import block_path, catalog

MIN_CENTRE_DISTANCE = 0.05  # m, centre to centre: the tightest the planner is asked to handle
MAX_CENTRE_DISTANCE = 0.075
MIN_GAP = 0.002  # footprints never touch (a resting contact would move the blocks in physics)
TRIES = 400
# The planner's grasps before yaw sampling and fitted openings (the baseline of the
# benchmark and the tests): fingers fully open, a box only across its width, a round
# brick at quarter turns from the arm's natural yaw.
PREVIOUS_GRASPS = GraspConfig(round_yaw_step=math.pi / 2, both_axes=False, finger_margins=(None,))


def _fits(x, y, yaw, shape, size, placed) -> bool:
    poly = footprint(x, y, yaw, shape, size)
    lo_x, hi_x = catalog.WORKSPACE_X
    lo_y, hi_y = catalog.WORKSPACE_Y
    if not (poly[:, 0].min() >= lo_x and poly[:, 0].max() <= hi_x and poly[:, 1].min() >= lo_y
            and poly[:, 1].max() <= hi_y):
        return False
    for px, py, other in placed:
        if math.hypot(x - px, y - py) < MIN_CENTRE_DISTANCE or not separated(poly, other, MIN_GAP):
            return False
    return True


def tight_scene(seed: int, n_objects: int = 10) -> list[dict]:
    """Rows of objects.csv: ``n_objects`` blocks in tight clusters (see the module docstring).

    Each block after the first goes next to a randomly chosen placed block, at a random
    bearing and centre distance; a draw that overlaps or leaves the workspace is redrawn
    (a block that finds no place after TRIES draws starts a new cluster anywhere).
    """
    rng = np.random.default_rng(seed)
    rows, placed = [], []
    while len(rows) < n_objects:
        shape, size = catalog.SHAPES[rng.integers(3)], catalog.SIZES[rng.integers(2)]
        yaw = round(float(rng.uniform(-math.pi, math.pi)), 4)
        for attempt in range(TRIES):
            if placed and attempt < TRIES // 2:
                px, py, _ = placed[rng.integers(len(placed))]
                d = rng.uniform(MIN_CENTRE_DISTANCE, MAX_CENTRE_DISTANCE)
                a = rng.uniform(-math.pi, math.pi)
                x, y = px + d * math.cos(a), py + d * math.sin(a)
            else:
                x, y = rng.uniform(*catalog.WORKSPACE_X), rng.uniform(*catalog.WORKSPACE_Y)
            x, y = round(float(x), 4), round(float(y), 4)
            if _fits(x, y, yaw, shape, size, placed):
                break
        else:
            raise RuntimeError(f"tight_scene({seed}): no place for block {len(rows)}; ask for fewer blocks")
        placed.append((x, y, footprint(x, y, yaw, shape, size)))
        rows.append({"participant_id": "tight", "object_id": f"o{len(rows):02d}", "x": x, "y": y,
                     "z": round(catalog.centre_height(shape, size), 4),
                     "colour": catalog.COLOURS[rng.integers(len(catalog.COLOURS))], "shape": shape, "size": size,
                     "yaw": yaw})
    return rows


def nearest_neighbour_distance(rows, object_id) -> float:
    """Centre-to-centre distance (m) from ``object_id`` to its nearest neighbour."""
    me = next(r for r in rows if r["object_id"] == object_id)
    return min(math.hypot(r["x"] - me["x"], r["y"] - me["y"]) for r in rows if r is not me)


class FingerOracle:
    """The Panda's two finger collision meshes (pybullet_data's finger.obj, as the robot's
    URDF places them) alone in a PyBullet client of their own with a scene's blocks:
    whether open fingers lowered straight down onto a block touch a neighbour, with
    no arm, IK or planner involved."""

    HAND_ABOVE_GRASP = 0.105  # panda_grasptarget below panda_hand
    FINGER_JOINT_Z = 0.0584  # finger joints below panda_hand

    def __init__(self, rows):
        self.client = p.connect(p.DIRECT)
        c = self.client
        self.bodies = {}
        for r in rows:
            self.bodies[r["object_id"]] = p.loadURDF(
                str(block_path(r["shape"], r["size"])), basePosition=(r["x"], r["y"], r["z"]),
                baseOrientation=p.getQuaternionFromEuler((0, 0, float(r["yaw"]))), useFixedBase=True,
                physicsClientId=c)
        mesh = pybullet_data.getDataPath() + "/franka_panda/meshes/collision/finger.obj"
        self.finger = p.createCollisionShape(p.GEOM_MESH, fileName=mesh, physicsClientId=c)
        self.rows = {r["object_id"]: r for r in rows}

    def close(self):
        p.disconnect(physicsClientId=self.client)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def hits(self, object_id, grasp_position, yaw, opening, approach=0.10, step=0.02) -> set[str]:
        """Neighbours the open fingers touch (distance < 0) on the vertical way from
        ``approach`` above the grasp point down to it, every ``step``."""
        hand_down = p.getQuaternionFromEuler((math.pi, 0.0, 0.0))
        turn = p.getQuaternionFromEuler((0.0, 0.0, yaw + math.pi))
        # The hand frame: z down, y along the closing axis (-sin yaw, cos yaw, 0).
        _, hand = p.multiplyTransforms((0, 0, 0), turn, (0, 0, 0), hand_down)
        flip = p.getQuaternionFromEuler((0.0, 0.0, math.pi))
        out = set()
        for dz in np.arange(0.0, approach + 1e-9, step):
            grasp = np.asarray(grasp_position, float) + (0.0, 0.0, dz)
            origin, _ = p.multiplyTransforms(grasp, hand, (0, 0, -self.HAND_ABOVE_GRASP), (0, 0, 0, 1))
            for side, local_orn in ((1.0, (0, 0, 0, 1)), (-1.0, flip)):
                pos, orn = p.multiplyTransforms(origin, hand, (0, side * opening, self.FINGER_JOINT_Z), local_orn)
                for oid, body in self.bodies.items():
                    r = self.rows[oid]
                    if oid == object_id or oid in out or math.dist((r["x"], r["y"]), pos[:2]) > 0.12:
                        continue  # the block itself, a neighbour already hit, or one out of reach
                    pts = p.getClosestPoints(bodyA=-1, bodyB=body, distance=0.0, collisionShapeA=self.finger,
                                             collisionShapePositionA=pos, collisionShapeOrientationA=orn,
                                             physicsClientId=self.client)
                    if any(pt[8] < 0.0 for pt in pts):
                        out.add(oid)
        return out
