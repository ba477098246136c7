"""A headless PyBullet world: the table, a participant's blocks and the Panda.

The world frame is the table frame of :mod:`robot_assets.catalog` (origin at the
centre of the table-top surface, +x toward the robot, +z up), so rows of
objects.csv and the renderer's camera poses need no conversion.  Every PyBullet
call passes the world's own ``physicsClientId``: several worlds can coexist.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

import numpy as np
import pybullet as p
import pybullet_data

from planner import panda
from robot_assets import asset_path, catalog
from robot_assets.build_urdfs import block_file

REQUIRED_COLUMNS = ("object_id", "x", "y", "z", "colour", "shape", "size")
TIME_STEP = 1.0 / 240.0  # physics step (s), PyBullet's default


class World:
    """The table, the blocks of one participant's scene and a Panda on the robot's side.

    Parameters
    ----------
    objects : rows of objects.csv (mappings with at least ``object_id, x, y, z,
        colour, shape, size``; ``yaw`` optional, radians about +z).
    robot_base_xy : where the Panda's base stands on the table top; it faces -x.
    gravity : m/s^2 along -z.

    Attributes
    ----------
    client : the PyBullet physics client id owned by this world.
    robot, table : body ids.
    arm_joints : the 7 arm joint indices; ``finger_joints`` the 2 finger joints.
    grasp_link : link index of the grasp point between the finger pads.
    home : Franka's ready configuration (7,).
    q_min, q_max, v_max, a_max : arm limits (Franka's datasheet).
    """

    def __init__(
        self,
        objects: Iterable[Mapping],
        *,
        robot_base_xy: Sequence[float] = catalog.ROBOT_BASE_XY,
        gravity: float = 9.81,
    ):
        rows = [dict(r) for r in objects]
        for i, row in enumerate(rows):
            missing = [c for c in REQUIRED_COLUMNS if c not in row or row[c] in ("", None)]
            if missing:
                raise ValueError(f"World: object row {i} lacks column(s) {', '.join(missing)}")
            catalog.geometry(row["shape"], row["size"])  # validates shape and size
            if row["colour"] not in catalog.RGBA:
                raise ValueError(f"World: object {row['object_id']!r} has unknown colour {row['colour']!r}")
        ids = [str(r["object_id"]) for r in rows]
        if len(set(ids)) != len(ids):
            raise ValueError("World: duplicate object_id in objects")

        self.client = p.connect(p.DIRECT)
        self._connected = True
        try:
            self._build(rows, robot_base_xy, gravity)
        except Exception:
            self.close()
            raise

    # -- construction -------------------------------------------------------
    def _build(self, rows, robot_base_xy, gravity):
        c = self.client
        p.setGravity(0.0, 0.0, -gravity, physicsClientId=c)
        p.setTimeStep(TIME_STEP, physicsClientId=c)
        self.table = p.loadURDF(str(asset_path("table.urdf")), useFixedBase=True, physicsClientId=c)

        self.robot_base_xy = (float(robot_base_xy[0]), float(robot_base_xy[1]))
        self.robot = p.loadURDF(
            str(pybullet_data.getDataPath() + "/" + panda.URDF),
            basePosition=(*self.robot_base_xy, 0.0),
            baseOrientation=p.getQuaternionFromEuler((0.0, 0.0, math.pi)),
            useFixedBase=True,
            flags=p.URDF_USE_SELF_COLLISION,
            physicsClientId=c,
        )
        joint_index, link_index = {}, {"panda_link0": -1}
        for j in range(p.getNumJoints(self.robot, physicsClientId=c)):
            info = p.getJointInfo(self.robot, j, physicsClientId=c)
            joint_index[info[1].decode()] = j
            link_index[info[12].decode()] = j
        self.arm_joints = tuple(joint_index[n] for n in panda.ARM_JOINT_NAMES)
        self.finger_joints = tuple(joint_index[n] for n in panda.FINGER_JOINT_NAMES)
        self.grasp_link = link_index[panda.GRASP_LINK_NAME]
        self.link_index = dict(link_index)
        self.hand_links = tuple(link_index[n] for n in ("panda_hand", "panda_leftfinger", "panda_rightfinger"))
        # All movable joints, in PyBullet's IK order.
        self.movable_joints = tuple(
            j
            for j in range(p.getNumJoints(self.robot, physicsClientId=c))
            if p.getJointInfo(self.robot, j, physicsClientId=c)[2] != p.JOINT_FIXED
        )
        for a, b in panda.ADJACENT_LINKS:
            p.setCollisionFilterPair(self.robot, self.robot, link_index[a], link_index[b], 0, physicsClientId=c)
        # The base is bolted to the table.
        p.setCollisionFilterPair(self.robot, self.table, -1, -1, 0, physicsClientId=c)

        self.home = panda.HOME.copy()
        self.q_min, self.q_max = panda.Q_MIN.copy(), panda.Q_MAX.copy()
        self.v_max, self.a_max = panda.V_MAX.copy(), panda.A_MAX.copy()
        self.set_arm(self.home, fingers=panda.FINGER_OPEN)

        self.objects: dict[str, dict] = {}
        self._bodies: dict[str, int] = {}
        self._initial_poses: dict[str, tuple] = {}
        for row in rows:
            oid = str(row["object_id"])
            yaw = float(row.get("yaw") or 0.0)
            if not math.isfinite(yaw):
                yaw = 0.0
            pos = (float(row["x"]), float(row["y"]), float(row["z"]))
            orn = p.getQuaternionFromEuler((0.0, 0.0, yaw))
            body = p.loadURDF(
                str(asset_path(block_file(row["shape"], row["size"]))), basePosition=pos, baseOrientation=orn,
                physicsClientId=c,
            )
            p.changeVisualShape(body, -1, rgbaColor=catalog.RGBA[row["colour"]], physicsClientId=c)
            self.objects[oid] = {**row, "object_id": oid, "yaw": yaw}
            self._bodies[oid] = body
            self._initial_poses[oid] = (pos, orn)
        self.obstacles: list[int] = []  # extra static bodies added with add_box

    # -- bodies --------------------------------------------------------------
    @property
    def object_ids(self) -> tuple[str, ...]:
        return tuple(self._bodies)

    def body_of(self, object_id: str) -> int:
        """PyBullet body id of a block; KeyError naming the id when unknown."""
        try:
            return self._bodies[str(object_id)]
        except KeyError:
            raise KeyError(f"World: no object {object_id!r}; known: {', '.join(self._bodies)}") from None

    def geometry_of(self, object_id: str) -> catalog.BlockGeometry:
        row = self.objects[str(object_id)] if str(object_id) in self.objects else None
        if row is None:
            self.body_of(object_id)  # raises the KeyError
        return catalog.geometry(row["shape"], row["size"])

    def object_pose(self, object_id: str) -> tuple[np.ndarray, float]:
        """Current (position (3,), yaw) of a block."""
        pos, orn = p.getBasePositionAndOrientation(self.body_of(object_id), physicsClientId=self.client)
        return np.array(pos), float(p.getEulerFromQuaternion(orn)[2])

    def reset_objects(self) -> None:
        """Puts every block back at its pose from objects.csv, at rest."""
        for oid, (pos, orn) in self._initial_poses.items():
            body = self._bodies[oid]
            p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=self.client)
            p.resetBaseVelocity(body, (0, 0, 0), (0, 0, 0), physicsClientId=self.client)

    def add_box(self, half_extents: Sequence[float], position: Sequence[float], yaw: float = 0.0,
                rgba: Sequence[float] = (0.5, 0.5, 0.5, 1.0)) -> int:
        """Adds a static box obstacle (for tests and scenes beyond the simulator's)."""
        c = self.client
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(half_extents), physicsClientId=c)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=list(half_extents), rgbaColor=list(rgba), physicsClientId=c)
        body = p.createMultiBody(0.0, col, vis, basePosition=list(position),
                                 baseOrientation=p.getQuaternionFromEuler((0, 0, yaw)), physicsClientId=c)
        self.obstacles.append(body)
        return body

    # -- the arm -------------------------------------------------------------
    def set_arm(self, q: Sequence[float], fingers: float | None = None) -> None:
        """Puts the arm at configuration ``q`` (7,) at rest; ``fingers`` sets each finger's opening."""
        c, r = self.client, self.robot
        for j, v in zip(self.arm_joints, q):
            p.resetJointState(r, j, float(v), 0.0, physicsClientId=c)
        if fingers is not None:
            for j in self.finger_joints:
                p.resetJointState(r, j, float(fingers), 0.0, physicsClientId=c)

    def arm_configuration(self) -> np.ndarray:
        states = p.getJointStates(self.robot, self.arm_joints, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def finger_opening(self) -> float:
        """Mean opening of one finger (m)."""
        states = p.getJointStates(self.robot, self.finger_joints, physicsClientId=self.client)
        return float(np.mean([s[0] for s in states]))

    def grasp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) and quaternion (x, y, z, w) of the grasp point for the current state."""
        s = p.getLinkState(self.robot, self.grasp_link, computeForwardKinematics=True, physicsClientId=self.client)
        return np.array(s[4]), np.array(s[5])

    def ee_position(self, q: Sequence[float] | None = None) -> np.ndarray:
        """Forward kinematics of the grasp point at ``q`` (default: the current state); state is kept."""
        if q is None:
            return self.grasp_pose()[0]
        return self.ee_positions(np.asarray(q, dtype=float)[None, :])[0]

    def ee_positions(self, qs: np.ndarray) -> np.ndarray:
        """Grasp-point positions (K, 3) for configurations (K, 7); the arm's state is restored."""
        keep = self.arm_configuration()
        out = np.empty((len(qs), 3))
        try:
            for k, q in enumerate(qs):
                self.set_arm(q)
                out[k] = self.grasp_pose()[0]
        finally:
            self.set_arm(keep)
        return out

    def within_limits(self, q: Sequence[float], tol: float = 1e-9) -> bool:
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.q_min - tol) and np.all(q <= self.q_max + tol))

    # -- collisions ----------------------------------------------------------
    def collisions(self, q: Sequence[float] | None = None, *, ignore_bodies: Iterable[int] = ()) -> list[tuple]:
        """Penetrating contacts of the robot at ``q`` (default: current state).

        Each item is ``(other_body, robot_link, other_link, distance)``; self
        collisions between non-adjacent links have ``other_body == robot``.  The
        arm is left at ``q``.
        """
        if q is not None:
            self.set_arm(q)
        c = self.client
        p.performCollisionDetection(physicsClientId=c)
        skip = set(ignore_bodies)
        hits = []
        for cp in p.getContactPoints(bodyA=self.robot, physicsClientId=c):
            if cp[8] < 0.0 and cp[2] not in skip:
                hits.append((cp[2], cp[3], cp[4], cp[8]))
        return hits

    def in_collision(self, q: Sequence[float] | None = None, *, ignore_bodies: Iterable[int] = ()) -> bool:
        return bool(self.collisions(q, ignore_bodies=ignore_bodies))

    # -- lifetime ------------------------------------------------------------
    def close(self) -> None:
        if getattr(self, "_connected", False):
            self._connected = False
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass

    @property
    def closed(self) -> bool:
        return not self._connected

    def __enter__(self) -> "World":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self.closed else f"client={self.client}"
        return f"World({len(self._bodies)} objects, {state})"
