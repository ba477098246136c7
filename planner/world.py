"""A headless PyBullet world: the table, a participant's blocks and the Panda.

The world frame is the table frame of :mod:`robot_assets.catalog` (origin at the
centre of the table-top surface, +x toward the robot, +z up), so rows of
objects.csv and the renderer's camera poses need no conversion.  Every PyBullet
call passes the world's own ``physicsClientId``: several worlds can coexist.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager

import numpy as np
import pybullet as p
import pybullet_data

from planner import panda
from robot_assets import asset_path, block_path, catalog

REQUIRED_COLUMNS = ("object_id", "x", "y", "z", "colour", "shape", "size")
TIME_STEP = 1.0 / 240.0  # physics step (s), PyBullet's default


def _row_pose(row: Mapping) -> tuple[tuple[float, float, float], tuple]:
    yaw = row.get("yaw")
    yaw = float(yaw) if yaw not in ("", None) else 0.0
    if not math.isfinite(yaw):
        yaw = 0.0
    pos = (float(row["x"]), float(row["y"]), float(row["z"]))
    return pos, p.getQuaternionFromEuler((0.0, 0.0, yaw))


def _reset_joints(client: int, body: int, joints: Sequence[int], values: Sequence[float]) -> None:
    # One call for all joints: several times faster than resetJointState per joint.
    p.resetJointStatesMultiDof(body, list(joints), [[float(v)] for v in values],
                               targetVelocities=[[0.0]] * len(joints), physicsClientId=client)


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
    client : the PyBullet physics client id owned by this world (dynamics,
        rendering); ``checker_client`` a kinematic copy used for collision
        queries and forward kinematics, with the same body ids.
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
        # A second, purely kinematic copy of the scene for collision queries and
        # forward kinematics: its blocks are static (no resting contacts to
        # recompute on every query) and planning never disturbs the physics.
        self.checker_client = p.connect(p.DIRECT)
        self._connected = True
        try:
            self._build(rows, robot_base_xy, gravity)
        except Exception:
            self.close()
            raise

    # -- construction -------------------------------------------------------
    def _load(self, c: int, rows, robot_base_xy, static_blocks: bool) -> tuple[int, int, dict[str, int]]:
        table = p.loadURDF(str(asset_path("table.urdf")), useFixedBase=True, physicsClientId=c)
        robot = p.loadURDF(
            str(pybullet_data.getDataPath() + "/" + panda.URDF),
            basePosition=(*robot_base_xy, 0.0),
            baseOrientation=p.getQuaternionFromEuler((0.0, 0.0, math.pi)),
            useFixedBase=True,
            flags=p.URDF_USE_SELF_COLLISION,
            physicsClientId=c,
        )
        link_index = {"panda_link0": -1}
        for j in range(p.getNumJoints(robot, physicsClientId=c)):
            link_index[p.getJointInfo(robot, j, physicsClientId=c)[12].decode()] = j
        for a, b in panda.ADJACENT_LINKS:
            p.setCollisionFilterPair(robot, robot, link_index[a], link_index[b], 0, physicsClientId=c)
        p.setCollisionFilterPair(robot, table, -1, -1, 0, physicsClientId=c)  # the base is bolted on
        bodies = {}
        for row in rows:
            pos, orn = _row_pose(row)
            body = p.loadURDF(
                str(block_path(row["shape"], row["size"])), basePosition=pos, baseOrientation=orn,
                useFixedBase=static_blocks, physicsClientId=c,
            )
            p.changeVisualShape(body, -1, rgbaColor=catalog.RGBA[row["colour"]], physicsClientId=c)
            bodies[str(row["object_id"])] = body
        return table, robot, bodies

    def _build(self, rows, robot_base_xy, gravity):
        c = self.client
        p.setGravity(0.0, 0.0, -gravity, physicsClientId=c)
        p.setTimeStep(TIME_STEP, physicsClientId=c)
        self.robot_base_xy = (float(robot_base_xy[0]), float(robot_base_xy[1]))
        self.table, self.robot, self._bodies = self._load(c, rows, self.robot_base_xy, static_blocks=False)
        _, robot_cc, self._cc_bodies = self._load(self.checker_client, rows, self.robot_base_xy, static_blocks=True)
        self.checker_robot = robot_cc
        assert robot_cc == self.robot and self._cc_bodies == self._bodies  # same load order, same ids

        joint_index, link_index = {}, {"panda_link0": -1}
        for j in range(p.getNumJoints(self.robot, physicsClientId=c)):
            info = p.getJointInfo(self.robot, j, physicsClientId=c)
            joint_index[info[1].decode()] = j
            link_index[info[12].decode()] = j
        self.arm_joints = tuple(joint_index[n] for n in panda.ARM_JOINT_NAMES)
        self.finger_joints = tuple(joint_index[n] for n in panda.FINGER_JOINT_NAMES)
        self._arm_list = list(self.arm_joints)
        self.grasp_link = link_index[panda.GRASP_LINK_NAME]
        self.link_index = dict(link_index)
        self.hand_links = tuple(link_index[n] for n in ("panda_hand", "panda_leftfinger", "panda_rightfinger"))

        self.home = panda.HOME.copy()
        self.q_min, self.q_max = panda.Q_MIN.copy(), panda.Q_MAX.copy()
        self.v_max, self.a_max = panda.V_MAX.copy(), panda.A_MAX.copy()
        self.set_arm(self.home, fingers=panda.FINGER_OPEN)
        self.set_checker_arm(self.home, fingers=panda.FINGER_OPEN)

        self.objects: dict[str, dict] = {}
        self._initial_poses: dict[str, tuple] = {}
        for row in rows:
            oid = str(row["object_id"])
            pos, orn = _row_pose(row)
            self.objects[oid] = {**row, "object_id": oid, "yaw": float(p.getEulerFromQuaternion(orn)[2])}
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
        self.sync_checker()

    def add_box(self, half_extents: Sequence[float], position: Sequence[float], yaw: float = 0.0,
                rgba: Sequence[float] = (0.5, 0.5, 0.5, 1.0)) -> int:
        """Adds a static box obstacle (for tests and scenes beyond the simulator's)."""
        ids = []
        for c in (self.client, self.checker_client):
            col = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(half_extents), physicsClientId=c)
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=list(half_extents), rgbaColor=list(rgba),
                                      physicsClientId=c)
            ids.append(p.createMultiBody(0.0, col, vis, basePosition=list(position),
                                         baseOrientation=p.getQuaternionFromEuler((0, 0, yaw)), physicsClientId=c))
        assert ids[0] == ids[1]
        self.obstacles.append(ids[0])
        return ids[0]

    @contextmanager
    def frozen_blocks(self, moving: str) -> Iterator[None]:
        """Within the block, every block but ``moving`` is static (mass 0) in the physics world.

        Plans keep clear of the other blocks, and resting contacts of 16 free
        blocks make every physics step about 8x slower; the masses come back on exit.
        """
        keep = self.body_of(moving)
        masses = {}
        try:
            for body in self._bodies.values():
                if body != keep:
                    masses[body] = p.getDynamicsInfo(body, -1, physicsClientId=self.client)[0]
                    p.changeDynamics(body, -1, mass=0.0, physicsClientId=self.client)
            yield
        finally:
            for body, mass in masses.items():
                p.changeDynamics(body, -1, mass=mass, physicsClientId=self.client)

    # -- the arm ----------------------------------------------------------------
    def _reset_arm(self, client: int, q: Sequence[float], fingers: float | None) -> None:
        _reset_joints(client, self.robot, self.arm_joints, q)
        if fingers is not None:
            _reset_joints(client, self.robot, self.finger_joints, (fingers, fingers))

    def set_arm(self, q: Sequence[float], fingers: float | None = None) -> None:
        """Puts the physics world's arm at ``q`` (7,) at rest; ``fingers`` sets each finger's opening (m)."""
        self._reset_arm(self.client, q, fingers)

    def set_checker_arm(self, q: Sequence[float], fingers: float | None = None) -> None:
        """Puts the kinematic checker's arm at ``q`` (and fingers); the physics world is untouched.

        :meth:`collision_free` leaves the fingers where they are, so planners
        open them here once before checking.
        """
        self._reset_arm(self.checker_client, q, fingers)

    def arm_configuration(self) -> np.ndarray:
        """The physics world's current arm configuration (7,)."""
        states = p.getJointStates(self.robot, self.arm_joints, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def finger_opening(self) -> float:
        """Mean opening of one finger (m) in the physics world."""
        states = p.getJointStates(self.robot, self.finger_joints, physicsClientId=self.client)
        return float(np.mean([s[0] for s in states]))

    def grasp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and quaternion (x, y, z, w) of the physics world's grasp point."""
        s = p.getLinkState(self.robot, self.grasp_link, computeForwardKinematics=True, physicsClientId=self.client)
        return np.array(s[4]), np.array(s[5])

    def grasp_pose_at(self, q: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics of the grasp point at ``q``; the physics world is untouched."""
        self.set_checker_arm(q)
        s = p.getLinkState(self.checker_robot, self.grasp_link, computeForwardKinematics=True,
                           physicsClientId=self.checker_client)
        return np.array(s[4]), np.array(s[5])

    def ee_position(self, q: Sequence[float] | None = None) -> np.ndarray:
        """Grasp-point position at ``q`` (default: the physics world's current arm); no state changes."""
        if q is None:
            return self.grasp_pose()[0]
        return self.grasp_pose_at(q)[0]

    def ee_positions(self, qs: np.ndarray) -> np.ndarray:
        """Grasp-point positions (K, 3) for configurations (K, 7)."""
        return np.array([self.grasp_pose_at(q)[0] for q in np.asarray(qs, dtype=float)]).reshape(-1, 3)

    def within_limits(self, q: Sequence[float], tol: float = 1e-9) -> bool:
        """Whether every joint of ``q`` is within Franka's limits (``tol`` rad of slack)."""
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.q_min - tol) and np.all(q <= self.q_max + tol))

    def limit_violation(self, q: Sequence[float], tol: float = 1e-9) -> str | None:
        """Which joint of ``q`` is outside which of Franka's limits, in words, or None
        when :meth:`within_limits`."""
        q = np.asarray(q, dtype=float)
        for i, (v, lo, hi) in enumerate(zip(q, self.q_min, self.q_max)):
            if not lo - tol <= v <= hi + tol:
                side, limit = ("lower", lo) if v < lo - tol else ("upper", hi)
                return (f"{panda.ARM_JOINT_NAMES[i]} at {v:.4f} rad is beyond its {side} limit {limit:.4f} rad "
                        f"(Franka's range {lo:.4f} .. {hi:.4f})")
        return None

    # -- collisions -------------------------------------------------------------
    def sync_checker(self) -> None:
        """Copies the blocks' current poses from the physics world into the collision checker."""
        for oid, body in self._bodies.items():
            pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
            p.resetBasePositionAndOrientation(self._cc_bodies[oid], pos, orn, physicsClientId=self.checker_client)

    def collisions(
        self,
        q: Sequence[float] | None = None,
        *,
        ignore_bodies: Iterable[int] = (),
        attached: tuple[int, tuple, tuple] | None = None,
        fingers: float | None = None,
    ) -> list[tuple]:
        """Penetrating contacts of the robot at ``q`` (default: the physics world's arm).

        Checked in the world's kinematic copy (the physics world is untouched;
        call :meth:`sync_checker` after blocks moved).  Each item is
        ``(other_body, robot_link, other_link, distance)``; self collisions
        between non-adjacent links have ``other_body == robot``.
        ``attached = (body, pos, quat)`` carries a block rigidly at that pose in
        the grasp frame: its contacts with anything but the hand count too,
        reported as ``(other_body, -2, other_link, distance)``.
        """
        c, r = self.checker_client, self.checker_robot
        self.set_checker_arm(self.arm_configuration() if q is None else q, fingers=fingers)
        skip = set(ignore_bodies)
        if attached is not None:
            body, rel_pos, rel_orn = attached
            skip.add(body)
            s = p.getLinkState(r, self.grasp_link, computeForwardKinematics=True, physicsClientId=c)
            pos, orn = p.multiplyTransforms(s[4], s[5], rel_pos, rel_orn)
            p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=c)
        p.performCollisionDetection(physicsClientId=c)
        hits = [
            (cp[2], cp[3], cp[4], cp[8])
            for cp in p.getContactPoints(bodyA=r, physicsClientId=c)
            if cp[8] < 0.0 and cp[2] not in skip
        ]
        if attached is not None:
            hand = set(self.hand_links)
            hits += [
                (cp[2], -2, cp[4], cp[8])
                for cp in p.getContactPoints(bodyA=attached[0], physicsClientId=c)
                if cp[8] < 0.0 and not (cp[2] == r and cp[4] in hand) and cp[2] not in ignore_bodies
            ]
        return hits

    def collision_free(self, q: Sequence[float]) -> bool:
        """Fast path of ``not in_collision(q)`` for planners (no attached block, nothing ignored)."""
        c, r = self.checker_client, self.checker_robot
        p.resetJointStatesMultiDof(r, self._arm_list, [[v] for v in q], physicsClientId=c)
        p.performCollisionDetection(physicsClientId=c)
        for cp in p.getContactPoints(bodyA=r, physicsClientId=c):
            if cp[8] < 0.0:
                return False
        return True

    def in_collision(self, q: Sequence[float] | None = None, **kwargs) -> bool:
        """Whether :meth:`collisions` finds any contact (same arguments)."""
        return bool(self.collisions(q, **kwargs))

    # -- lifetime ---------------------------------------------------------------
    def close(self) -> None:
        """Disconnects both PyBullet clients; idempotent."""
        if getattr(self, "_connected", False):
            self._connected = False
            for c in (self.client, self.checker_client):
                try:
                    p.disconnect(physicsClientId=c)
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
