"""planner.World: assets, frames, several clients, resets and collision queries."""
from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from demo.participants.scene import make_scene
from planner import World, panda
from robot_assets import asset_path, block_path, catalog


@pytest.fixture(scope="module")
def rows():
    return make_scene(np.random.default_rng(3), "p00")


@pytest.fixture(scope="module")
def world(rows):
    with World(rows) as w:
        yield w


def test_every_catalogue_block_has_an_asset():
    for shape in catalog.SHAPES:
        for size in catalog.SIZES:
            assert block_path(shape, size).is_file()
    assert asset_path("table.urdf").is_file()


def test_blocks_sit_where_objects_csv_puts_them(world, rows):
    for row in rows:
        pos, yaw = world.object_pose(row["object_id"])
        np.testing.assert_allclose(pos, [row["x"], row["y"], row["z"]], atol=1e-9)
        assert math.isclose(yaw, row["yaw"], abs_tol=1e-6)
        # Block bottom on the table top (z = 0 in the table frame): AABB of the body.
        lo, hi = p.getAABB(world.body_of(row["object_id"]), physicsClientId=world.client)
        g = catalog.geometry(row["shape"], row["size"])
        assert abs(lo[2]) < 4e-3  # PyBullet pads AABBs by its collision margin
        assert abs(hi[2] - (g.height + catalog.STUD_HEIGHT)) < 4e-3
        rgba = p.getVisualShapeData(world.body_of(row["object_id"]), physicsClientId=world.client)[0][7]
        np.testing.assert_allclose(rgba, catalog.RGBA[row["colour"]], atol=1e-6)


def test_table_top_is_world_z_zero(world):
    lo, hi = p.getAABB(world.table, physicsClientId=world.client)
    assert abs(hi[2]) < 4e-3
    assert abs((hi[0] - lo[0]) - catalog.TABLE_SIZE[0]) < 1e-2
    # Joint 1 sits 0.333 m above the base, which stands on the table top.
    shoulder = p.getLinkState(world.robot, world.arm_joints[0], physicsClientId=world.client)[4]
    np.testing.assert_allclose(shoulder, [*catalog.ROBOT_BASE_XY, 0.333], atol=1e-6)


def test_home_is_collision_free_and_points_down_toward_the_table(world):
    assert world.arm_joints == (0, 1, 2, 3, 4, 5, 6)
    assert world.within_limits(world.home)
    assert not world.in_collision(world.home)
    world.set_arm(world.home)
    pos, quat = world.grasp_pose()
    # Hand pointing down: the grasp frame's z axis is the world's -z.
    z_axis = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)[:, 2]
    np.testing.assert_allclose(z_axis, [0, 0, -1], atol=1e-3)
    assert pos[0] < catalog.ROBOT_BASE_XY[0]  # in front of the robot, over the table
    assert pos[2] > 0.3


def test_ee_position_matches_link_state_and_keeps_the_arm(world):
    q = world.home + np.array([0.3, 0.2, -0.1, 0.2, 0.1, -0.2, 0.4])
    world.set_arm(world.home)
    fk = world.ee_position(q)
    np.testing.assert_allclose(world.arm_configuration(), world.home, atol=1e-12)
    world.set_arm(q)
    np.testing.assert_allclose(world.grasp_pose()[0], fk, atol=1e-12)
    world.set_arm(world.home)


def test_collision_query_sees_table_blocks_and_self(world, rows):
    # Any configuration with the grasp point below the table top, over the
    # table, must touch the table.
    rng = np.random.default_rng(1)
    found = 0
    for _ in range(300):
        q = rng.uniform(world.q_min, world.q_max)
        e = world.ee_position(q)
        if e[2] < -0.02 and abs(e[0]) < 0.45 and abs(e[1]) < 0.65:
            found += 1
            assert any(h[0] == world.table for h in world.collisions(q)), q
    assert found >= 3
    # A block moved to the hand's location is reported as that block.
    world.set_arm(world.home)
    pos = p.getLinkState(world.robot, world.link_index["panda_hand"], physicsClientId=world.client)[4]
    body = world.body_of(rows[0]["object_id"])
    p.resetBasePositionAndOrientation(body, pos, (0, 0, 0, 1), physicsClientId=world.client)
    assert not world.in_collision(world.home)  # the checker has not seen the move yet
    world.sync_checker()
    assert any(h[0] == body for h in world.collisions(world.home))
    world.reset_objects()
    assert not world.in_collision(world.home)
    pos, _ = world.object_pose(rows[0]["object_id"])
    np.testing.assert_allclose(pos, [rows[0]["x"], rows[0]["y"], rows[0]["z"]], atol=1e-12)


def test_self_collision_between_non_adjacent_links(world):
    # Elbow folded fully and wrist turned back: the hand meets the upper arm.
    hits = []
    rng = np.random.default_rng(0)
    for _ in range(400):
        q = rng.uniform(world.q_min, world.q_max)
        hits += [h for h in world.collisions(q) if h[0] == world.robot]
    assert hits, "no self-collision found among 400 random configurations"
    world.set_arm(world.home)
    pairs = {tuple(sorted((h[1], h[2]))) for h in hits}
    names = {v: k for k, v in world.link_index.items()}
    adjacent = {tuple(sorted((world.link_index[a], world.link_index[b]))) for a, b in panda.ADJACENT_LINKS}
    assert not pairs & adjacent, [(names[a], names[b]) for a, b in pairs & adjacent]


def test_frozen_blocks_are_static_inside_and_get_their_masses_back(rows):
    with World(rows[:3]) as w:
        ids = w.object_ids
        mass = {o: p.getDynamicsInfo(w.body_of(o), -1, physicsClientId=w.client)[0] for o in ids}
        assert all(m > 0 for m in mass.values())
        with pytest.raises(RuntimeError):
            with w.frozen_blocks(ids[0]):
                got = {o: p.getDynamicsInfo(w.body_of(o), -1, physicsClientId=w.client)[0] for o in ids}
                assert got[ids[0]] == mass[ids[0]] and got[ids[1]] == 0.0 and got[ids[2]] == 0.0
                raise RuntimeError("masses come back on an error too")
        assert {o: p.getDynamicsInfo(w.body_of(o), -1, physicsClientId=w.client)[0] for o in ids} == mass


def test_several_worlds_coexist_and_close(rows):
    a, b = World(rows[:2]), World(rows[2:5])
    try:
        assert a.client != b.client
        assert len(a.object_ids) == 2 and len(b.object_ids) == 3
        assert p.getNumBodies(physicsClientId=b.client) == 2 + 3
    finally:
        a.close()
    assert a.closed and not b.closed
    b.close()
    b.close()  # idempotent


def test_bad_rows_are_named(rows):
    bad = dict(rows[0], shape="pyramid")
    with pytest.raises(ValueError, match="pyramid"):
        World([bad])
    with pytest.raises(ValueError, match="colour"):
        World([dict(rows[0], colour="purple")])
    with pytest.raises(ValueError, match="duplicate"):
        World([rows[0], rows[0]])
    with pytest.raises(ValueError, match="lacks"):
        World([{k: v for k, v in rows[0].items() if k != "x"}])
    with World(rows[:1]) as w, pytest.raises(KeyError, match="o99"):
        w.body_of("o99")
