"""plan_pick: correct, limit-respecting, collision-free plans and every failure reason."""
from __future__ import annotations

import math
import time

import numpy as np
import pybullet as p
import pytest

from demo.participants.scene import make_scene
from planner import REASONS, PlanConfig, PlanningError, World, first_collision, plan_pick
from planner.grasp import FINGER_MARGINS, reachable, top_down_grasps
from planner.plan import densify, plan_motion
from planner.trajectory import TimingConfig
from robot_assets import catalog

SCENE_SEED = 0


@pytest.fixture(scope="module")
def rows():
    return make_scene(np.random.default_rng(SCENE_SEED), "p00")


@pytest.fixture(scope="module")
def world(rows):
    with World(rows) as w:
        yield w


@pytest.fixture(scope="module")
def plans(world, rows):
    # One block of each shape, plus the block nearest to the robot (the hardest IK).
    picked = {r["shape"]: r["object_id"] for r in rows}
    picked["near"] = max(rows, key=lambda r: r["x"])["object_id"]
    return {oid: plan_pick(world, oid, seed=1) for oid in set(picked.values())}


def _collision_free_dense(world, qs, step=0.01, fingers=None):
    """Independent re-check: every joint moves at most ``step`` between checked states,
    with the fingers open ``fingers`` (m each; None: as they are)."""
    for a, b in zip(qs[:-1], qs[1:]):
        n = max(1, math.ceil(np.abs(b - a).max() / step))
        for k in range(n + 1):
            q = a + (b - a) * k / n
            if world.collisions(q, fingers=fingers) or not world.within_limits(q):
                return False
    return True


def test_plans_end_at_a_top_down_grasp_aligned_with_the_block(world, plans):
    for oid, plan in plans.items():
        assert plan.object_id == oid
        K = len(plan.times)
        assert plan.waypoints.shape == (K, 7) and plan.ee_path.shape == (K, 3)
        assert np.all(np.diff(plan.times) > 0) and plan.times[0] == 0.0
        np.testing.assert_allclose(plan.waypoints[0], world.home, atol=1e-9)
        np.testing.assert_allclose(plan.waypoints[-1], plan.q_grasp, atol=1e-9)
        pos, yaw = world.object_pose(oid)
        g_pos, g_orn = world.grasp_pose_at(plan.waypoints[-1])
        np.testing.assert_allclose(g_pos[:2], pos[:2], atol=2e-4)
        geo = world.geometry_of(oid)
        assert pos[2] - 0.5 * geo.height < g_pos[2] < pos[2] + 0.5 * geo.height
        R = np.array(p.getMatrixFromQuaternion(g_orn)).reshape(3, 3)
        np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=2e-3)  # pointing down
        closing = R[:, 1]  # the fingers move along the hand's y axis
        if world.objects[oid]["shape"] != "cylinder":
            # On these roomy tables every box is gripped across its width (its local y).
            block_y = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
            assert abs(closing @ block_y) > 0.999
        # The fingers open just beyond the block's side, by the roomier margin.
        assert plan.grasp.span == geo.width
        assert plan.grasp.opening == pytest.approx(0.5 * geo.width + FINGER_MARGINS[0])


def test_plans_are_collision_free_at_001_rad_and_within_limits(world, plans):
    for plan in plans.values():
        # With the fingers as open as the plan opens them (execute does the same).
        assert _collision_free_dense(world, plan.waypoints, fingers=plan.grasp.opening)
        assert first_collision(world, plan.waypoints, 0.01, fingers=plan.grasp.opening) is None
        # The sampled waypoints follow the trajectory itself.
        np.testing.assert_allclose(plan.trajectory.position(plan.times), plan.waypoints, atol=1e-12)


def test_velocity_and_acceleration_limits_on_a_dense_sampling(world, plans):
    timing = TimingConfig()
    v_lim = world.v_max * timing.velocity_scale
    a_lim = world.a_max * timing.acceleration_scale
    for plan in plans.values():
        dt = 1e-3
        t = np.arange(0.0, plan.duration_s, dt)
        q = plan.trajectory.position(t)
        v = np.diff(q, axis=0) / dt
        a = np.diff(q, n=2, axis=0) / dt**2
        assert np.all(np.abs(v) <= v_lim * (1 + 1e-3) + 1e-6)
        assert np.all(np.abs(a) <= a_lim * (1 + 1e-2) + 1e-3)
        assert np.all(np.abs(v) <= world.v_max) and np.all(np.abs(a) <= world.a_max)
        # At rest at both ends.
        np.testing.assert_allclose(plan.trajectory.velocity([0.0, plan.duration_s]), 0.0, atol=1e-9)


def test_motion_cost_is_consistent(world, plans):
    for plan in plans.values():
        assert plan.planning_time_s > 0
        assert plan.duration_s == pytest.approx(plan.times[-1])
        # Triangle inequality: no path is shorter than the straight line.
        assert plan.joint_path_length_rad >= np.linalg.norm(plan.waypoints[-1] - plan.waypoints[0]) - 1e-9
        ee0, ee1 = world.ee_position(plan.waypoints[0]), world.ee_position(plan.waypoints[-1])
        assert plan.ee_path_length_m >= np.linalg.norm(ee1 - ee0) - 1e-9
        np.testing.assert_allclose(plan.ee_path, world.ee_positions(plan.waypoints), atol=1e-12)


def test_approach_is_a_vertical_straight_line(world, plans):
    for plan in plans.values():
        approach_start = plan.trajectory.starts[-2]
        ts = np.linspace(approach_start, plan.duration_s, 40)
        ee = world.ee_positions(plan.trajectory.position(ts))
        target = plan.grasp.position
        np.testing.assert_allclose(ee[:, :2], np.broadcast_to(target[:2], (40, 2)), atol=1e-3)
        assert ee[0, 2] - target[2] == pytest.approx(0.10, abs=1e-3)


def test_same_seed_same_plan(world, rows):
    oid = rows[5]["object_id"]
    cfg = PlanConfig(direct_first=False)  # exercise OMPL's random trees
    a = plan_pick(world, oid, seed=7, config=cfg)
    b = plan_pick(world, oid, seed=7, config=cfg)
    assert a.planner == "RRTConnect"
    np.testing.assert_array_equal(a.waypoints, b.waypoints)
    assert _collision_free_dense(world, a.waypoints, fingers=a.grasp.opening)


def test_physics_world_is_untouched_by_planning(world, rows):
    world.set_arm(world.home)
    plan_pick(world, rows[3]["object_id"], start=world.home, seed=0)
    np.testing.assert_allclose(world.arm_configuration(), world.home, atol=1e-12)


# -- the coarse check and the planner's resolution --------------------------------------
@pytest.fixture()
def plate_world(rows):
    """A thin plate across the hand's arc when joint 1 turns from -0.5 to +0.5."""
    with World(rows[:1]) as w:
        qa, qb = w.home.copy(), w.home.copy()
        qa[0], qb[0] = -0.5, 0.5
        mid = w.home.copy()
        mid[0] = 0.0
        hand = w.ee_position(mid)
        w.add_box((0.15, 0.004, 0.15), (hand[0], hand[1], hand[2]))
        yield w, qa, qb


def test_recheck_catches_a_coarse_plan_through_a_thin_obstacle(plate_world):
    w, qa, qb = plate_world
    assert not w.in_collision(qa) and not w.in_collision(qb)
    coarse = np.array([qa, qb])
    # Checking a coarse plan only at its waypoints misses the plate ...
    assert first_collision(w, coarse, max_step=1.0) is None
    assert len(densify(coarse, 1.0)) == 2
    # ... the 0.01 rad re-check does not.
    k = first_collision(w, coarse, max_step=0.01)
    assert k is not None
    assert any(h[0] in w.obstacles for h in w.collisions(densify(coarse, 0.01)[k]))


def test_planner_goes_around_the_thin_obstacle(plate_world):
    w, qa, qb = plate_world
    path, traj, name = plan_motion(w, qa, qb, seed=3)
    assert name == "RRTConnect"  # the straight motion is blocked
    times, qs = traj.sample(0.02)
    assert _collision_free_dense(w, qs)


def test_the_plan_does_not_depend_on_the_machines_speed(plate_world, monkeypatch):
    """A time-bounded path simplification shortcuts less on a slow (or loaded) machine,
    so the same seed gave another path there; the plan around the plate must be the
    same however long each collision check takes."""
    w, qa, qb = plate_world
    fast, _, name = plan_motion(w, qa, qb, seed=3)
    check = World.collision_free

    def slow(self, q, *args, **kwargs):
        time.sleep(1e-3)
        return check(self, q, *args, **kwargs)

    monkeypatch.setattr(World, "collision_free", slow)
    slowed, _, name_slowed = plan_motion(w, qa, qb, seed=3)
    assert name == name_slowed == "RRTConnect"
    np.testing.assert_array_equal(fast, slowed)


# -- failure reasons ---------------------------------------------------------------------
def test_failure_reasons_are_the_documented_ones():
    assert set(REASONS) == {"unreachable", "no_ik", "blocked", "timeout", "start_in_collision",
                            "start_out_of_limits", "goal_out_of_limits"}
    with pytest.raises(ValueError):
        PlanningError("bad luck")


def test_unreachable_block(rows):
    far = dict(rows[0], object_id="far", x=-0.47, y=0.0)  # the participant's edge of the table
    with World([far]) as w:
        with pytest.raises(PlanningError) as err:
            plan_pick(w, "far")
        assert err.value.reason == "unreachable"


def test_no_ik_when_the_block_is_covered(rows):
    row = rows[0]
    with World([row]) as w:
        # A lid just above the block's studs: the hand cannot get there.
        w.add_box((0.06, 0.06, 0.005), (row["x"], row["y"], 0.07))
        with pytest.raises(PlanningError) as err:
            plan_pick(w, row["object_id"])
        assert err.value.reason == "no_ik"


def test_timeout(plate_world):
    w, qa, qb = plate_world
    cfg = PlanConfig(time_limit=1e-6, direct_first=False)
    with pytest.raises(PlanningError) as err:
        plan_motion(w, qa, qb, seed=0, config=cfg)
    assert err.value.reason == "timeout"
    # plan_pick reports it the same way.
    with pytest.raises(PlanningError) as err:
        plan_pick(w, w.object_ids[0], start=qa, config=cfg)
    assert err.value.reason == "timeout"


def test_start_in_collision_and_out_of_limits(world, rows):
    q = world.home.copy()
    q[3] = -0.01  # elbow beyond Franka's -0.0698 limit
    with pytest.raises(PlanningError) as err:
        plan_pick(world, rows[0]["object_id"], start=q)
    assert err.value.reason == "start_out_of_limits"
    assert "panda_joint4" in str(err.value) and "upper limit -0.0698" in str(err.value)
    # Hand pushed into the table.
    rng = np.random.default_rng(0)
    while True:
        q = rng.uniform(world.q_min, world.q_max)
        if any(h[0] == world.table for h in world.collisions(q)):
            break
    with pytest.raises(PlanningError) as err:
        plan_pick(world, rows[0]["object_id"], start=q)
    assert err.value.reason == "start_in_collision"
    with pytest.raises(KeyError):
        plan_pick(world, "o99")
    with pytest.raises(ValueError):
        plan_pick(world, rows[0]["object_id"], start=[0.0, 1.0])


@pytest.mark.parametrize("joint, value, side, limit", [(4, -0.01, "upper", "-0.0698"), (7, -3.0, "lower", "-2.8973"),
                                                       (1, 3.0, "upper", "2.8973")])
def test_a_goal_outside_the_joint_limits_names_the_joint_and_the_limit(world, joint, value, side, limit):
    # Franka's datasheet: joint 4 in [-3.0718, -0.0698]; joints 1 and 7 within +-2.8973.
    q = world.home.copy()
    q[joint - 1] = value
    with pytest.raises(PlanningError) as err:
        plan_motion(world, world.home, q)
    assert err.value.reason == "goal_out_of_limits"
    assert f"panda_joint{joint} at {value:.4f} rad is beyond its {side} limit {limit} rad" in str(err.value)
    # Just inside the limit (and collision free there) it plans.
    q[joint - 1] = float(limit) + (0.001 if side == "lower" else -0.001)
    path, _, _ = plan_motion(world, world.home, q)
    np.testing.assert_allclose(path[-1], q)


def test_every_simulated_block_is_reachable(world, rows):
    for r in rows:
        assert reachable(world, top_down_grasps(world, r["object_id"])[0].position)
    # The workspace corners too (the simulator's jitter stays inside them).
    for x in catalog.WORKSPACE_X:
        for y in catalog.WORKSPACE_Y:
            assert reachable(world, (x, y, 0.02))
