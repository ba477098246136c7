"""The preview's Panda stands where the world's does: the mirror's links and the ghosts'
are the physics world's, and the drawn gripper is over the projected grasp point.

PyBullet's ``getBasePositionAndOrientation`` gives a base's centre of mass, 0.05 m above
the Panda's link frame; the preview once loaded its copies there and drew them 5 cm high.
Link states come back in single precision (2**-24 ~ 6e-8 m at 1 m), hence ``ATOL``.
"""
from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from planner import panda
from planner import preview as pv
from planner.preview.markers import place_ghosts
from planner.preview.mirror import base_frame
from planner.preview.style import DEFAULT_STYLE
from tests.planner.preview.pixels import ik_plan

ATOL = 1e-6  # m; the bug was 0.05


@pytest.fixture(scope="module")
def configurations(world, rows):
    """Home, two grasps above blocks and two random configurations within the limits."""
    rng = np.random.default_rng(3)
    return np.array([world.home, ik_plan(world, rows[6]["object_id"]).waypoints[-1],
                     ik_plan(world, rows[2]["object_id"]).waypoints[-1],
                     *rng.uniform(world.q_min, world.q_max, size=(2, 7))])


def link_frames(client, body, links):
    states = [p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client) for link in links]
    return np.array([[*s[4], *s[5]] for s in states])


def test_the_mirror_base_is_where_the_world_loaded_the_panda(stage, world):
    pos, orn = base_frame(stage.client, stage.mirror.robot)
    np.testing.assert_allclose(pos, (*world.robot_base_xy, 0.0), atol=ATOL)  # World._load's basePosition
    np.testing.assert_allclose(np.abs(np.dot(orn, p.getQuaternionFromEuler((0.0, 0.0, math.pi)))), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.concatenate(p.getBasePositionAndOrientation(stage.mirror.robot,
                                                                             physicsClientId=stage.client)),
                               np.concatenate(p.getBasePositionAndOrientation(world.robot,
                                                                              physicsClientId=world.client)),
                               atol=ATOL)  # and its centre of mass where the world's is


def test_the_mirror_links_are_the_worlds(stage, world, configurations):
    links = range(p.getNumJoints(world.robot, physicsClientId=world.client))
    try:
        for q, fingers in zip(configurations, np.linspace(0.0, panda.FINGER_OPEN, len(configurations))):
            world.set_arm(q, fingers=fingers)
            stage.sync()
            np.testing.assert_allclose(link_frames(stage.client, stage.mirror.robot, links),
                                       link_frames(world.client, world.robot, links), atol=ATOL)
    finally:
        world.set_arm(world.home, fingers=panda.FINGER_OPEN)


def test_the_ghosts_and_the_path_are_the_worlds_kinematics(stage, world, configurations):
    holo = stage.holograms
    arm_links = [j for j in range(p.getNumJoints(world.robot, physicsClientId=world.client))
                 if j not in world.finger_joints]  # the ghosts' fingers stay closed
    place_ghosts(holo, configurations, DEFAULT_STYLE)
    try:
        for ghost, q in zip(holo.ghosts, configurations):
            world.set_checker_arm(q)
            np.testing.assert_allclose(link_frames(stage.client, ghost, arm_links),
                                       link_frames(world.checker_client, world.checker_robot, arm_links), atol=ATOL)
    finally:
        world.set_checker_arm(world.home, fingers=panda.FINGER_OPEN)
    np.testing.assert_allclose(holo.ee_positions(configurations), world.ee_positions(configurations), atol=ATOL)
    holo.park_all()  # the forward kinematics do not depend on where the first ghost waits
    np.testing.assert_allclose(holo.ee_positions(configurations), world.ee_positions(configurations), atol=ATOL)


def test_the_drawn_gripper_is_over_the_projected_grasp_point(stage, world, configurations):
    """A camera 0.3 m out along the fingers' axis, the fingertips down in the image: the
    world's grasp point, projected in numpy, lies on the drawn gripper, at most 4 px
    (9 mm) above its lowest pixel, the finger tips (5 cm would be 28 px)."""
    hand = world.link_index["panda_hand"]
    try:
        for q in configurations[:3]:  # the grippers of the random ones may be out of sight or below the table
            world.set_arm(q, fingers=panda.FINGER_OPEN)
            grasp, _ = world.grasp_pose()
            orn = p.getLinkState(world.robot, hand, computeForwardKinematics=True, physicsClientId=world.client)[5]
            axes = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)  # columns: the hand's x, y, z
            cam = pv.Camera(eye=tuple(grasp + 0.3 * axes[:, 1]), target=tuple(grasp), up=tuple(-axes[:, 2]),
                            fov_y_deg=40.0, width=160, height=120)
            img = pv.render_preview(stage, guess_id=None, target_id=None, camera=cam, size=cam.size,
                                    show_overlays=False)
            rgb, _, seg = stage.capture_scene(cam)
            gripper = seg == stage.mirror.robot
            u, v = (int(c) for c in pv.project(cam, grasp[None])[0])
            assert gripper[v - 1:v + 2, u - 1:u + 2].all(), "the grasp point is not on the drawn gripper"
            np.testing.assert_array_equal(img[v, u], rgb[v, u])  # the preview shows that pixel of it
            tip = np.flatnonzero(gripper[:, u]).max()
            assert 0 <= tip - v <= 4, (tip, v)
    finally:
        world.set_arm(world.home, fingers=panda.FINGER_OPEN)
