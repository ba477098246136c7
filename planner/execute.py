"""Carrying out a PickPlan in physics: follow the trajectory with position
control, close the gripper, lift the block straight up, carry it to the handover
zone near the participant and release it there.

The carry and place motions are planned (in the world's kinematic checker, with
the block attached to the hand) before the physics runs, so a failure to plan
them is reported without moving anything.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from planner import panda
from planner.grasp import hand_orientation, natural_yaw
from planner.ik import solve_ik
from planner.plan import PickPlan, PlanConfig, PlanningError, _straight_line, plan_motion
from planner.trajectory import CurveSegment, Trajectory
from planner.world import TIME_STEP, World
from robot_assets import catalog

MIN_LIFT = 0.05  # a pick succeeds only if the block rose at least this much (m)


@dataclass(frozen=True)
class ExecuteConfig:
    """Settings of :func:`execute`.

    zone_xy, zone_radius : the handover zone (table frame) the block must end in.
    release_height : gap (m) between the block's bottom and the table when released.
    carry_height : lift (m) above the grasp before carrying, and above the release point.
    close_time, settle_time, release_time : seconds of simulated time for the gripper.
    position_gain, velocity_gain : PyBullet position-control gains of the arm.
    """

    zone_xy: tuple[float, float] = catalog.HANDOVER_ZONE_XY
    zone_radius: float = catalog.HANDOVER_ZONE_RADIUS
    release_height: float = 0.01
    carry_height: float = 0.10
    close_time: float = 0.4
    settle_time: float = 0.15
    release_time: float = 0.4
    position_gain: float = 0.3
    velocity_gain: float = 1.0
    plan: PlanConfig = field(default_factory=PlanConfig)


@dataclass
class ExecutionResult:
    """Outcome of :func:`execute`; ``reason`` is "ok" or what went wrong."""

    success: bool
    reason: str
    lift_height_m: float
    final_xy: tuple[float, float]
    distance_to_zone_m: float
    sim_time_s: float
    carry_planner: str = ""
    tracking_error_rad: float = 0.0  # largest arm tracking error while following the plan


def _carry_motions(world: World, plan: PickPlan, cfg: ExecuteConfig, seed: int):
    """Trajectories (carry to above the zone, lower to the release point, lift away) and the carry's planner."""
    oid = plan.object_id
    body = world.body_of(oid)
    pcfg = cfg.plan
    # The block's pose in the grasp frame, as it will be held.
    g_pos, g_orn = world.grasp_pose_at(plan.q_grasp)
    b_pos, b_orn = p.getBasePositionAndOrientation(body, physicsClientId=world.client)
    inv_p, inv_o = p.invertTransform(g_pos, g_orn)
    rel = p.multiplyTransforms(inv_p, inv_o, b_pos, b_orn)
    attached = (body, rel[0], rel[1])
    below = float(b_pos[2] - g_pos[2])  # block centre relative to the grasp point
    half_h = 0.5 * world.geometry_of(oid).height

    zx, zy = cfg.zone_xy
    release = np.array([zx, zy, half_h + cfg.release_height - below])
    above = release + np.array([0.0, 0.0, cfg.carry_height])
    orn = hand_orientation(natural_yaw(world, (zx, zy)))

    def free(q):
        return world.within_limits(q) and not world.collisions(q, attached=attached, fingers=0.0)

    try:
        q_above = solve_ik(world, above, orn, plan.q_pregrasp, rng=np.random.default_rng(seed),
                           config=pcfg.ik, accept=free)
        if q_above is None:
            raise PlanningError("no_ik", "no collision-free IK above the handover zone")
        lower = _straight_line(world, q_above, above, release, orn, pcfg)
        if lower is None:
            raise PlanningError("no_ik", "no straight-line descent into the handover zone")
        path, carry, name = plan_motion(world, plan.q_pregrasp, q_above, seed, config=pcfg, free=free)
    finally:
        world.sync_checker()  # the attached block was moved in the checker
    v = world.v_max * pcfg.timing.velocity_scale
    a = world.a_max * pcfg.timing.acceleration_scale
    descend = Trajectory([CurveSegment(lower)], v, a)
    ascend = Trajectory([CurveSegment(lower[::-1])], v, a)
    return carry, descend, ascend, name


class _Runner:
    """Steps the physics world while commanding the arm and fingers."""

    def __init__(self, world: World, cfg: ExecuteConfig, body: int):
        self.w, self.cfg, self.body = world, cfg, body
        self.t = 0.0
        self.fingers = panda.FINGER_OPEN
        self.z0 = p.getBasePositionAndOrientation(body, physicsClientId=world.client)[0][2]
        self.max_z = self.z0
        self.track = 0.0

    def _step(self, q, qd):
        w, c = self.w, self.w.client
        p.setJointMotorControlArray(
            w.robot, w.arm_joints, p.POSITION_CONTROL, targetPositions=list(q), targetVelocities=list(qd),
            forces=list(panda.EFFORT_MAX), positionGains=[self.cfg.position_gain] * 7,
            velocityGains=[self.cfg.velocity_gain] * 7, physicsClientId=c,
        )
        p.setJointMotorControlArray(
            w.robot, w.finger_joints, p.POSITION_CONTROL, targetPositions=[self.fingers] * 2,
            forces=[panda.FINGER_FORCE] * 2, physicsClientId=c,
        )
        p.stepSimulation(physicsClientId=c)
        self.t += TIME_STEP
        z = p.getBasePositionAndOrientation(self.body, physicsClientId=c)[0][2]
        self.max_z = max(self.max_z, z)

    def follow(self, traj: Trajectory, track: bool = False):
        n = int(math.ceil(traj.duration / TIME_STEP))
        ts = np.minimum(np.arange(1, n + 1) * TIME_STEP, traj.duration)
        qs, qds = traj.position(ts), traj.velocity(ts)
        for q, qd in zip(qs, qds):
            self._step(q, qd)
            if track:
                self.track = max(self.track, float(np.abs(self.w.arm_configuration() - q).max()))
        return qs[-1]

    def hold(self, q, seconds: float):
        for _ in range(int(math.ceil(seconds / TIME_STEP))):
            self._step(q, np.zeros(7))


def execute(world: World, plan: PickPlan, *, seed: int = 0, config: ExecuteConfig = ExecuteConfig()) -> ExecutionResult:
    """Runs ``plan`` in the physics world, then carries the block to the handover zone.

    The arm is first put at the plan's start.  Success: the block rose at least
    MIN_LIFT and came to rest within the zone after release.  Blocks are not
    put back; call ``world.reset_objects()`` for that.
    """
    body = world.body_of(plan.object_id)
    world.sync_checker()
    try:
        carry, descend, ascend, carry_name = _carry_motions(world, plan, config, seed)
    except PlanningError as exc:
        pos = p.getBasePositionAndOrientation(body, physicsClientId=world.client)[0]
        return ExecutionResult(False, f"carry planning failed ({exc})", 0.0, (pos[0], pos[1]),
                               math.dist(pos[:2], config.zone_xy), 0.0)

    world.set_arm(plan.start, fingers=panda.FINGER_OPEN)
    # The other blocks are frozen (static) while the arm moves: the plans keep
    # clear of them, and resting contacts of 16 free blocks would make every
    # physics step about 8x slower.
    frozen = {}
    for b in world._bodies.values():
        if b != body:
            frozen[b] = p.getDynamicsInfo(b, -1, physicsClientId=world.client)[0]
            p.changeDynamics(b, -1, mass=0.0, physicsClientId=world.client)
    try:
        run = _Runner(world, config, body)
        q = run.follow(plan.trajectory, track=True)
        run.hold(q, config.settle_time)
        run.fingers = 0.0
        run.hold(q, config.close_time)
        q = run.follow(plan.retreat)
        lift = run.max_z - run.z0
        q = run.follow(carry)
        q = run.follow(descend)
        run.hold(q, config.settle_time)
        run.fingers = panda.FINGER_OPEN
        run.hold(q, config.release_time)
        q = run.follow(ascend)
        run.hold(q, config.settle_time)
    finally:
        for b, mass in frozen.items():
            p.changeDynamics(b, -1, mass=mass, physicsClientId=world.client)

    pos = p.getBasePositionAndOrientation(body, physicsClientId=world.client)[0]
    dist = math.dist(pos[:2], config.zone_xy)
    on_table = abs(pos[2] - 0.5 * world.geometry_of(plan.object_id).height) < 0.01
    if lift < MIN_LIFT:
        reason = f"not lifted (rose {lift:.3f} m)"
    elif dist > config.zone_radius:
        reason = f"released outside the zone ({dist:.3f} m from its centre)"
    elif not on_table:
        reason = f"block not resting on the table (z={pos[2]:.3f})"
    else:
        reason = "ok"
    world.sync_checker()
    return ExecutionResult(reason == "ok", reason, float(lift), (float(pos[0]), float(pos[1])), float(dist),
                           run.t, carry_name, run.track)


def execution_time_s(world: World, plan: PickPlan, *, seed: int = 0,
                     config: ExecuteConfig = ExecuteConfig()) -> float:
    """The simulated time :func:`execute` takes for ``plan``, without physics: the
    same trajectories and holds, each rounded up to whole physics steps (so it
    equals ``ExecutionResult.sim_time_s``).  NaN if the carry to the handover zone
    cannot be planned."""
    world.sync_checker()
    try:
        carry, descend, ascend, _ = _carry_motions(world, plan, config, seed)
    except PlanningError:
        return math.nan
    steps = lambda s: math.ceil(s / TIME_STEP)  # noqa: E731
    follow = [plan.trajectory.duration, plan.retreat.duration, carry.duration, descend.duration, ascend.duration]
    # the holds of execute(), in its order: settle, close, (retreat, carry, descend) settle, release, settle
    hold = [config.settle_time, config.close_time, config.settle_time, config.release_time, config.settle_time]
    return (sum(steps(d) for d in follow) + sum(steps(h) for h in hold)) * TIME_STEP
