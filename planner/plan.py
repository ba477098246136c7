"""Pick planning: top-down grasp, IK, OMPL RRTConnect transfer, straight-line
approach, simplification and time parameterisation, with the motion's cost.

OMPL objects live only inside :func:`_rrt_connect`; state values are copied out
into numpy before it returns (the nanobind bindings must not outlive them).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from planner import panda
from planner.grasp import APPROACH_DISTANCE, Grasp, GraspConfig, grasp_candidates, grasp_height, reachable
from planner.ik import IKConfig, cartesian_path, solve_ik
from planner.trajectory import CurveSegment, TimingConfig, Trajectory, polyline_segments
from planner.world import World

# OMPL informs on every solve; keep warnings and errors only.
ou.setLogLevel(ou.LOG_WARN)

# goal_out_of_limits: a joint goal of plan_motion beyond Franka's limits (IK
# solutions are always within them).
# blocked: every top-down grasp's approach hits a neighbouring block (the detail
# names the neighbour and its distance).
REASONS = ("unreachable", "no_ik", "blocked", "timeout", "start_in_collision", "start_out_of_limits",
           "goal_out_of_limits")


class PlanningError(RuntimeError):
    """A pick could not be planned; ``reason`` is one of :data:`REASONS`."""

    def __init__(self, reason: str, detail: str = ""):
        if reason not in REASONS:
            raise ValueError(f"PlanningError: unknown reason {reason!r}")
        self.reason, self.detail = reason, detail
        super().__init__(f"{reason}: {detail}" if detail else reason)


@dataclass(frozen=True)
class PlanConfig:
    """Settings of :func:`plan_pick`.

    time_limit : seconds RRTConnect may search before the plan fails with "timeout".
    check_resolution : largest joint-space step (rad, Euclidean, hence also per
        joint) between collision checks along every motion.
    approach_distance : length (m) of the vertical straight-line approach.
    approach_step : Cartesian spacing (m) of the approach's IK samples.
    max_ik_jump : largest joint change (rad) between consecutive approach samples.
    direct_first : check the straight joint-space motion with OMPL's motion
        validator before growing RRTConnect trees (most transfers over a free
        table are straight lines; RRTConnect runs when that motion is blocked).
    grasp : which grasp yaws and finger openings are tried (planner.grasp.GraspConfig).
    """

    time_limit: float = 1.0
    check_resolution: float = 0.01
    approach_distance: float = APPROACH_DISTANCE
    approach_step: float = 0.01
    max_ik_jump: float = 0.08
    direct_first: bool = True
    ik: IKConfig = field(default_factory=IKConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)
    grasp: GraspConfig = field(default_factory=GraspConfig)


@dataclass
class PickPlan:
    """A planned pick: the whole motion from ``start`` to the grasp, and its cost.

    waypoints (K, 7) at ``times`` (K,) sample ``trajectory`` at most
    ``timing.sample_dt`` apart and at every corner; ``ee_path`` (K, 3) is the
    grasp point along them.  ``retreat`` lifts the block straight back up.
    """

    object_id: str
    waypoints: np.ndarray
    times: np.ndarray
    ee_path: np.ndarray
    planning_time_s: float
    joint_path_length_rad: float
    ee_path_length_m: float
    duration_s: float
    grasp: Grasp
    q_pregrasp: np.ndarray
    q_grasp: np.ndarray
    trajectory: Trajectory
    retreat: Trajectory
    stage_times_s: dict = field(default_factory=dict)
    planner: str = "RRTConnect"  # or "direct" when the straight joint motion was free

    @property
    def start(self) -> np.ndarray:
        return self.waypoints[0]


# -- path checks ------------------------------------------------------------------
def densify(path: np.ndarray, max_step: float) -> np.ndarray:
    """Straight-line interpolation of ``path`` so that no joint moves more than ``max_step`` per step."""
    path = np.asarray(path, float)
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(math.ceil(np.abs(b - a).max() / max_step)))
        out.append(a + np.outer(np.arange(1, n + 1) / n, b - a))
    return np.vstack(out)


def first_collision(world: World, path: np.ndarray, max_step: float = 0.01, **collision_kwargs) -> int | None:
    """Index into ``densify(path, max_step)`` of the first state in collision or out of limits, or None."""
    dense = densify(path, max_step)
    for k, q in enumerate(dense):
        if not world.within_limits(q) or world.in_collision(q, **collision_kwargs):
            return k
    return None


# -- the stages ---------------------------------------------------------------------
def _curve_hits(world: World, curve: CurveSegment, max_step: float) -> list[int] | None:
    """None when ``curve`` is within the limits and collision free at ``max_step``; else the
    bodies touched at its first bad state (empty: out of limits or a self collision)."""
    d1, _ = curve.bounds()
    n = max(2, int(math.ceil(d1.max() / max_step)) + 1)
    for q in curve.position(np.linspace(0.0, 1.0, n)):
        if not world.within_limits(q):
            return []
        if not world.collision_free(q):
            return sorted({h[0] for h in world.collisions(q) if h[0] != world.robot})
    return None


def _rrt_connect(world: World, q_start: np.ndarray, q_goal: np.ndarray, seed: int, cfg: PlanConfig, free):
    """RRTConnect + simplification in the 7-D joint space; ``free(q) -> bool`` is the validity check.

    Returns (path (M, 7), planner name); raises PlanningError("timeout") when
    no exact solution is found within ``cfg.time_limit``.
    """
    # Reseeding OMPL's seed generator makes every planner created afterwards
    # deterministic; OMPL logs an error about it once sampling has started.
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(int(seed) % (2**31 - 1) + 1)
    ou.setLogLevel(level)

    space = ob.RealVectorStateSpace(7)
    bounds = ob.RealVectorBounds(7)
    for i in range(7):
        bounds.setLow(i, float(world.q_min[i]))
        bounds.setHigh(i, float(world.q_max[i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    errors: list[BaseException] = []

    def valid(state) -> bool:
        try:
            return free([state[i] for i in range(7)])
        except BaseException as exc:  # never let an exception cross into OMPL
            errors.append(exc)
            return False

    setup.setStateValidityChecker(valid)
    si = setup.getSpaceInformation()
    si.setStateValidityCheckingResolution(cfg.check_resolution / space.getMaximumExtent())
    setup.setPlanner(og.RRTConnect(si))
    start, goal = space.allocState(), space.allocState()
    for i in range(7):
        start[i], goal[i] = float(q_start[i]), float(q_goal[i])
    setup.setStartAndGoalStates(start, goal)
    if cfg.direct_first:
        si.setup()
        direct = si.checkMotion(start, goal)
        if errors:
            raise errors[0]
        if direct:
            return np.array([q_start, q_goal], dtype=float), "direct"
    setup.solve(cfg.time_limit)
    if errors:
        raise errors[0]
    if not setup.haveExactSolutionPath():
        raise PlanningError("timeout", f"RRTConnect found no path in {cfg.time_limit} s")
    # Shortcut until nothing improves (no time bound): with OMPL's generator
    # reseeded above, the same inputs give the same path on every run and machine;
    # a time-bounded simplification does not.
    path = setup.getSolutionPath()
    og.PathSimplifier(si).simplifyMax(path)
    out = np.array([[path.getState(k)[i] for i in range(7)] for k in range(path.getStateCount())])
    if errors:
        raise errors[0]
    return out, "RRTConnect"


def parameterise(world: World, segments, timing: TimingConfig) -> Trajectory:
    """The trajectory along ``segments`` within ``timing``'s fractions of the world's velocity
    and acceleration limits (every motion the robot makes is timed here)."""
    return Trajectory(segments, world.v_max * timing.velocity_scale, world.a_max * timing.acceleration_scale)


def _length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def _as_configuration(q, name: str) -> np.ndarray:
    q = np.asarray(q, dtype=float).reshape(-1)
    if q.shape != (7,) or not np.all(np.isfinite(q)):
        raise ValueError(f"{name} must be 7 finite joint values, got {q!r}")
    return q


def _check_limits(world: World, q: np.ndarray, name: str) -> None:
    """Raises PlanningError ``{name}_out_of_limits`` naming the joint and the limit."""
    problem = world.limit_violation(q)
    if problem is not None:
        raise PlanningError(f"{name}_out_of_limits", f"{name} {np.round(q, 4).tolist()}: {problem}")


def _blocked_detail(world: World, object_id: str, blockers: dict[str, int], n_grasps: int) -> str:
    """Which neighbours stood in the way of how many grasps, and how far away they are."""
    pos, _ = world.object_pose(object_id)

    def describe(oid: str) -> str:
        other, _ = world.object_pose(oid)
        geo = world.geometry_of(oid)
        d = float(np.linalg.norm(other[:2] - pos[:2]))
        return f"{oid} ({geo.size} {geo.shape}, {100 * d:.1f} cm centre to centre) in {blockers[oid]}"

    geo = world.geometry_of(object_id)
    names = sorted(blockers, key=lambda o: (-blockers[o], o))
    return (f"every top-down grasp of {object_id} ({geo.size} {geo.shape}) hits a neighbour on the way down: "
            + ", ".join(describe(o) for o in names) + f" of {n_grasps} grasps")


def plan_pick(world: World, object_id: str, start=None, seed: int = 0, *, config: PlanConfig = PlanConfig()) -> PickPlan:
    """Plans a top-down pick of ``object_id`` from ``start`` (default ``world.home``).

    Uses the blocks' current poses in the physics world; the physics world is not
    changed.  The grasps of ``config.grasp`` are tried in
    :func:`planner.grasp.top_down_grasps`'s order (those whose fingertips would land on
    a neighbour are not tried); the first whose IK, approach and
    transfer exist is planned.  Raises :class:`PlanningError` (reason
    ``unreachable``, ``no_ik``, ``blocked`` naming the neighbours in the way and
    their distance, ``timeout``, ``start_in_collision`` or ``start_out_of_limits``,
    naming the joint and its limit) and KeyError for an unknown object.
    """
    t_begin = time.perf_counter()
    world.body_of(object_id)
    q_start = _as_configuration(world.home if start is None else start, "start")
    world.sync_checker()
    world.set_checker_arm(q_start, fingers=panda.FINGER_OPEN)
    _check_limits(world, q_start, "start")
    hits = world.collisions(q_start)
    if hits:
        raise PlanningError("start_in_collision", f"start touches body {hits[0][0]} (robot link {hits[0][1]})")

    position = np.array([*world.object_pose(object_id)[0][:2], grasp_height(world, object_id)])
    if not reachable(world, position):
        raise PlanningError("unreachable", f"{object_id} at {np.round(position, 3).tolist()} is beyond the arm's reach")

    rng = np.random.default_rng(seed)
    chosen = None
    blockers: dict[str, int] = {}  # neighbour -> grasps it stands in the way of
    tried = 0
    for g in grasp_candidates(world, object_id, config.grasp):
        tried += 1
        if g.blocked_by is not None:  # the fingertips alone would land on it
            blockers[g.blocked_by] = blockers.get(g.blocked_by, 0) + 1
            continue
        world.set_checker_arm(q_start, fingers=g.opening)  # the fingers open before the arm moves
        pre = g.pregrasp(config.approach_distance)
        q_pre = solve_ik(world, pre, g.orientation, q_start, rng=rng, config=config.ik, accept=world.collision_free)
        if q_pre is None:
            continue
        approach = cartesian_path(world, q_pre, pre, g.position, g.orientation, step=config.approach_step,
                                  max_jump=config.max_ik_jump, config=config.ik)
        if approach is None:
            continue
        curve = CurveSegment(approach)
        hits = _curve_hits(world, curve, config.check_resolution)
        if hits is not None:
            for oid in world.object_ids:
                if oid != str(object_id) and world.body_of(oid) in hits:
                    blockers[oid] = blockers.get(oid, 0) + 1
            continue
        if not world.collision_free(q_start):  # with these fingers' opening
            raise PlanningError("start_in_collision", f"start touches an obstacle with the fingers open "
                                f"{g.opening:.3f} m for {object_id}")
        chosen = g, q_pre, approach, curve
        break
    if chosen is None:
        if not tried:
            raise PlanningError("no_ik", f"the gripper (0.08 m) cannot span {object_id} across any of its sides")
        if blockers:
            raise PlanningError("blocked", _blocked_detail(world, object_id, blockers, tried))
        raise PlanningError("no_ik", f"no collision-free IK for a top-down grasp of {object_id} and its approach")
    g, q_pre, approach, curve = chosen
    t_ik = time.perf_counter()

    transfer, planner_name = _rrt_connect(world, q_start, q_pre, seed, config, world.collision_free)
    t_rrt = time.perf_counter()

    traj = parameterise(world, [*polyline_segments(transfer), curve], config.timing)
    retreat = parameterise(world, [CurveSegment(approach[::-1])], config.timing)
    times, waypoints = traj.sample(config.timing.sample_dt)
    t_end = time.perf_counter()

    ee_path = world.ee_positions(waypoints)
    return PickPlan(
        object_id=str(object_id),
        waypoints=waypoints,
        times=times,
        ee_path=ee_path,
        planning_time_s=t_end - t_begin,
        joint_path_length_rad=_length(waypoints),
        ee_path_length_m=_length(ee_path),
        duration_s=traj.duration,
        grasp=g,
        q_pregrasp=q_pre,
        q_grasp=approach[-1].copy(),
        trajectory=traj,
        retreat=retreat,
        planner=planner_name,
        stage_times_s={"ik": t_ik - t_begin, "rrt_simplify": t_rrt - t_ik, "parameterise": t_end - t_rrt},
    )


def plan_motion(world: World, q_from, q_to, seed: int = 0, *, config: PlanConfig = PlanConfig(),
                free=None) -> tuple[np.ndarray, Trajectory, str]:
    """A collision-free joint motion q_from -> q_to: (path (M, 7), trajectory, planner name).

    ``free(q) -> bool`` replaces the world's collision check (for a carried
    block); raises PlanningError like :func:`plan_pick`, with ``goal_out_of_limits``
    for a goal outside Franka's limits and ``no_ik`` for a goal in collision.
    """
    q_from = _as_configuration(q_from, "q_from")
    q_to = _as_configuration(q_to, "q_to")
    free = world.collision_free if free is None else free
    for name, q in (("start", q_from), ("goal", q_to)):
        _check_limits(world, q, name)
        if not free(q):
            raise PlanningError("start_in_collision" if name == "start" else "no_ik", f"{name} in collision")
    path, name = _rrt_connect(world, q_from, q_to, seed, config, free=free)
    return path, parameterise(world, polyline_segments(path), config.timing), name


def plan_home(world: World, start, seed: int = 0, *, config: PlanConfig = PlanConfig()) -> dict:
    """Cost of the motion from ``start`` back to ``world.home``: planning time, lengths and
    duration.  Checked with the fingers as open as the physics world's are now."""
    t0 = time.perf_counter()
    world.sync_checker()
    start = _as_configuration(start, "start")
    world.set_checker_arm(start, fingers=world.finger_opening())
    path, traj, name = plan_motion(world, start, world.home, seed, config=config)
    elapsed = time.perf_counter() - t0
    times, qs = traj.sample(config.timing.sample_dt)
    return {
        "planner": name,
        "planning_time_s": elapsed,
        "joint_path_length_rad": _length(qs),
        "ee_path_length_m": _length(world.ee_positions(qs)),
        "duration_s": traj.duration,
        "waypoints": qs,
        "times": times,
    }
