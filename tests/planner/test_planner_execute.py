"""execute: a planned pick carried out in physics lifts the block and hands it over."""
from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from demo.participants.scene import make_scene
from planner import ExecuteConfig, World, execute, plan_pick
from planner.execute import MIN_LIFT
from planner.grasp import APPROACH_DISTANCE
from robot_assets import catalog


@pytest.fixture(scope="module")
def rows():
    return make_scene(np.random.default_rng(4), "p00")


@pytest.fixture(scope="module")
def world(rows):
    with World(rows) as w:
        yield w


def test_pick_and_hand_over_one_block_of_each_shape(world, rows):
    chosen = {}
    for r in rows:
        chosen.setdefault(r["shape"], r)
    for r in chosen.values():
        oid = r["object_id"]
        others = {o: world.object_pose(o)[0] for o in world.object_ids if o != oid}
        plan = plan_pick(world, oid, seed=0)
        result = execute(world, plan)
        assert result.success, (oid, result.reason)
        assert result.reason == "ok"
        # Independent of the result object: where the block is now.
        pos, _ = world.object_pose(oid)
        zone = np.array(catalog.HANDOVER_ZONE_XY)
        assert np.linalg.norm(pos[:2] - zone) <= catalog.HANDOVER_ZONE_RADIUS
        assert pos[2] == pytest.approx(r["z"], abs=5e-3)  # resting on the table
        np.testing.assert_allclose(result.final_xy, pos[:2], atol=1e-9)
        assert result.lift_height_m >= MIN_LIFT
        # The lift is measured over the retreat: straight back up the approach, block in hand.
        assert result.lift_height_m == pytest.approx(APPROACH_DISTANCE, abs=5e-3)
        assert result.tracking_error_rad < 0.05
        # Nothing else moved.
        for o, before in others.items():
            np.testing.assert_allclose(world.object_pose(o)[0], before, atol=1e-6)
        world.reset_objects()
        np.testing.assert_allclose(world.object_pose(oid)[0], [r["x"], r["y"], r["z"]], atol=1e-12)


def test_a_second_pick_after_reset_starts_from_where_the_arm_is(world, rows):
    oid = rows[1]["object_id"]
    plan = plan_pick(world, oid, start=world.arm_configuration(), seed=2)
    np.testing.assert_allclose(plan.waypoints[0], world.arm_configuration(), atol=1e-12)
    assert execute(world, plan).success
    world.reset_objects()


def test_unreachable_zone_fails_without_moving_anything(world, rows):
    oid = rows[2]["object_id"]
    plan = plan_pick(world, oid, seed=0)
    q_before = world.arm_configuration()
    result = execute(world, plan, config=ExecuteConfig(zone_xy=(-2.0, 0.0)))
    assert not result.success and "carry planning failed" in result.reason
    np.testing.assert_allclose(world.arm_configuration(), q_before, atol=1e-12)
    np.testing.assert_allclose(world.object_pose(oid)[0], [rows[2][k] for k in "xyz"], atol=1e-9)


def test_a_block_the_gripper_misses_is_reported_not_lifted(world, rows):
    # Move the block 6 cm aside after planning: the fingers close on air.
    oid = rows[3]["object_id"]
    plan = plan_pick(world, oid, seed=0)
    body = world.body_of(oid)
    pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=world.client)
    p.resetBasePositionAndOrientation(body, (pos[0] + 0.06, pos[1], pos[2]), orn, physicsClientId=world.client)
    result = execute(world, plan)
    assert not result.success and result.reason.startswith("not lifted")
    assert result.lift_height_m < MIN_LIFT
    assert math.isfinite(result.distance_to_zone_m)
    world.reset_objects()
