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
from planner.ik import cartesian_path, solve_ik
from planner.plan import PickPlan, PlanConfig, PlanningError, parameterise, plan_motion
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
        lower = cartesian_path(world, q_above, above, release, orn, step=pcfg.approach_step,
                               max_jump=pcfg.max_ik_jump, config=pcfg.ik)
        if lower is None:
            raise PlanningError("no_ik", "no straight-line descent into the handover zone")
        path, carry, name = plan_motion(world, plan.q_pregrasp, q_above, seed, config=pcfg, free=free)
    finally:
        world.sync_checker()  # the attached block was moved in the checker
    descend = parameterise(world, [CurveSegment(lower)], pcfg.timing)
    ascend = parameterise(world, [CurveSegment(lower[::-1])], pcfg.timing)
    return carry, descend, ascend, name


@dataclass(frozen=True)
class Step:
    """One move of :func:`execute`: follow ``motion``, or (without one) hold the arm
    still for ``hold_s`` seconds; ``fingers`` (opening per finger, m), when given,
    is commanded from the step's start."""

    name: str
    motion: Trajectory | None = None
    hold_s: float = 0.0
    fingers: float | None = None

    @property
    def physics_steps(self) -> int:
        """Whole physics steps the move takes (its duration rounded up)."""
        return math.ceil((self.hold_s if self.motion is None else self.motion.duration) / TIME_STEP)


@dataclass(frozen=True)
class Choreography:
    """The moves of a pick and handover, in order, and the planner of the carry."""

    steps: tuple[Step, ...]
    carry_planner: str

    @property
    def sim_time_s(self) -> float:
        return sum(s.physics_steps for s in self.steps) * TIME_STEP


def choreography(world: World, plan: PickPlan, *, seed: int = 0, config: ExecuteConfig = ExecuteConfig()) -> Choreography:
    """What :func:`execute` does with ``plan``: follow it (the fingers open as far as the
    plan's grasp, ``plan.grasp.opening``), settle, close the fingers, lift straight back
    up, carry the block above the handover zone, lower it, settle, open the fingers as
    far again, rise, settle.  The carry is planned in the kinematic checker (the physics
    world is untouched); raises PlanningError when it cannot be."""
    carry, descend, ascend, name = _carry_motions(world, plan, config, seed)
    c = config
    return Choreography((
        Step("pick", plan.trajectory, fingers=plan.grasp.opening),
        Step("settle", hold_s=c.settle_time),
        Step("close", hold_s=c.close_time, fingers=0.0),
        Step("retreat", plan.retreat),
        Step("carry", carry),
        Step("descend", descend),
        Step("settle", hold_s=c.settle_time),
        Step("release", hold_s=c.release_time, fingers=plan.grasp.opening),
        Step("rise", ascend),
        Step("settle", hold_s=c.settle_time),
    ), name)


class _Runner:
    """Steps the physics world while commanding the arm and fingers."""

    def __init__(self, world: World, cfg: ExecuteConfig, body: int):
        self.w, self.cfg, self.body = world, cfg, body
        self.t = 0.0
        self.fingers = world.finger_opening()  # until a step commands them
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

    def run(self, step: Step, q, track: bool = False):
        """Carries out ``step`` from the arm's commanded configuration ``q``; returns the last one."""
        if step.fingers is not None:
            self.fingers = step.fingers
        n = step.physics_steps
        if step.motion is None:
            for _ in range(n):
                self._step(q, np.zeros(7))
            return q
        traj = step.motion
        ts = np.minimum(np.arange(1, n + 1) * TIME_STEP, traj.duration)
        qs, qds = traj.position(ts), traj.velocity(ts)
        for q, qd in zip(qs, qds):
            self._step(q, qd)
            if track:
                self.track = max(self.track, float(np.abs(self.w.arm_configuration() - q).max()))
        return qs[-1]


def execute(world: World, plan: PickPlan, *, seed: int = 0, config: ExecuteConfig = ExecuteConfig()) -> ExecutionResult:
    """Runs ``plan`` in the physics world, then carries the block to the handover zone.

    The arm is first put at the plan's start.  Success: the block rose at least
    MIN_LIFT and came to rest within the zone after release.  Blocks are not
    put back; call ``world.reset_objects()`` for that.
    """
    body = world.body_of(plan.object_id)
    world.sync_checker()
    try:
        moves = choreography(world, plan, seed=seed, config=config)
    except PlanningError as exc:
        pos = p.getBasePositionAndOrientation(body, physicsClientId=world.client)[0]
        return ExecutionResult(False, f"carry planning failed ({exc})", 0.0, (pos[0], pos[1]),
                               math.dist(pos[:2], config.zone_xy), 0.0)

    # The fingers open as far as the plan's grasp was checked with, no further.
    world.set_arm(plan.start, fingers=plan.grasp.opening)
    with world.frozen_blocks(plan.object_id):
        run = _Runner(world, config, body)
        q, lift = plan.start, 0.0
        for step in moves.steps:
            q = run.run(step, q, track=step.name == "pick")
            if step.name == "retreat":  # the lift counts before the carry moves the block around
                lift = run.max_z - run.z0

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
                           run.t, moves.carry_planner, run.track)


def execution_time_s(world: World, plan: PickPlan, *, seed: int = 0,
                     config: ExecuteConfig = ExecuteConfig()) -> float:
    """The simulated time :func:`execute` takes for ``plan``, without physics: the
    same trajectories and holds, each rounded up to whole physics steps (so it
    equals ``ExecutionResult.sim_time_s``).  NaN if the carry to the handover zone
    cannot be planned."""
    world.sync_checker()
    try:
        return choreography(world, plan, seed=seed, config=config).sim_time_s
    except PlanningError:
        return math.nan
