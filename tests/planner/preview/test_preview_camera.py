"""Cameras and projection (planner/preview/camera.py), against closed-form pinhole
geometry, PyBullet's own matrices and where a real render puts a block."""
from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from fusion.data.head_pose import head_rotation, ray_angles, ray_direction
from planner import preview as pv
from robot_assets import catalog
from tests.planner.preview.pixels import SMALL, colour_mask, component_centroid


def test_camera_matrices_are_pybullets(world):
    cam = pv.first_person_camera(((-0.7, 0.1, 0.45), 0.2, 0.5, -0.3), size=SMALL)
    view = p.computeViewMatrix(cam.eye, cam.target, cam.up, physicsClientId=world.client)
    proj = p.computeProjectionMatrixFOV(cam.fov_y_deg, cam.width / cam.height, cam.near, cam.far,
                                        physicsClientId=world.client)
    mine = cam.pybullet_matrices()
    np.testing.assert_allclose(mine[0], view, atol=1e-6)
    np.testing.assert_allclose(mine[1], proj, atol=1e-6)


def test_first_person_camera_is_the_head_frame():
    xyz, roll, pitch, yaw = (-0.7, 0.05, 0.4), 0.3, 0.45, 0.25
    cam = pv.first_person_camera((xyz, roll, pitch, yaw), size=(640, 480))
    facing = np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), -math.sin(pitch)])
    r = head_rotation(roll, pitch, yaw)
    np.testing.assert_allclose(r[:, 0], facing, atol=1e-12)  # the spec's facing ray
    np.testing.assert_allclose(ray_direction(pitch, yaw), facing, atol=1e-15)
    np.testing.assert_allclose(ray_angles(2.5 * facing), (pitch, yaw), atol=1e-12)
    q = p.getQuaternionFromEuler((roll, pitch, yaw))  # intrinsic z-y-x == PyBullet's Euler
    np.testing.assert_allclose(np.array(p.getMatrixFromQuaternion(q)).reshape(3, 3), r, atol=1e-12)
    # Horizontal field of view 60 deg: focal length from the image width.
    assert cam.focal_px == pytest.approx(320.0 / math.tan(math.radians(30.0)), rel=1e-9)
    # Pinhole projection in closed form: d ahead, a to the head's left, b up.
    d, a, b = 0.8, 0.07, -0.05
    pt = np.array(xyz) + d * r[:, 0] + a * r[:, 1] + b * r[:, 2]
    uv = pv.project(cam, pt)[0]
    f = cam.focal_px
    np.testing.assert_allclose(uv, [320.0 - f * a / d, 240.0 - f * b / d], atol=1e-6)
    assert np.all(np.isnan(pv.project(cam, np.array(xyz) - 0.5 * r[:, 0])))  # behind the eye


def test_project_takes_the_camera_explicitly(world):
    with pytest.raises(TypeError, match="project: camera must be a Camera"):
        pv.project(world, [0.0, 0.0, 0.0])  # no hidden "last camera" of a world
    with pytest.raises(ValueError, match="3 coordinates"):
        pv.project(pv.overview_camera(SMALL), [0.0, 0.0])


def test_block_on_the_facing_ray_lands_at_the_image_centre(stage, rows):
    # A block whose same-coloured twins are well apart from it, seen from the nominal head.
    head = np.array(catalog.PARTICIPANT_HEAD)
    for row in rows:
        same = [r for r in rows if r["colour"] == row["colour"] and r is not row]
        d0 = np.array([row["x"], row["y"], row["z"]]) - head
        angles = [math.degrees(math.acos(np.dot(d0, d1) / np.linalg.norm(d0) / np.linalg.norm(d1)))
                  for d1 in (np.array([r["x"], r["y"], r["z"]]) - head for r in same)]
        if min(angles) > 9.0:
            break
    else:  # pragma: no cover - the fixed scene has one
        pytest.fail("no isolated block in the scene")
    centre = np.array([row["x"], row["y"], row["z"]])
    _, _, pitch, yaw = pv.nominal_head_pose(centre)
    w, h = SMALL
    for roll in (0.0, 0.35):
        img = pv.render_preview(stage, guess_id=None, target_id=None, head_pose=(head, roll, pitch, yaw),
                                size=SMALL, show_overlays=False)
        mask = colour_mask(img, row["colour"])
        c = component_centroid(mask, (w / 2, h / 2))
        assert c is not None, f"centre pixel is not the {row['colour']} block"
        assert np.hypot(*(c - [w / 2, h / 2])) < 4.0
    # Turning the head left by 8 deg moves the block right by f tan(8 deg).
    delta = math.radians(8.0)
    img = pv.render_preview(stage, guess_id=None, target_id=None, head_pose=(head, 0.0, pitch, yaw + delta),
                            size=SMALL, show_overlays=False)
    cam = pv.make_camera("first_person", head_pose=(head, 0.0, pitch, yaw + delta), size=SMALL)
    expect_du = cam.focal_px * math.tan(delta)
    mask = colour_mask(img, row["colour"])
    c = component_centroid(mask, (w / 2 + expect_du, h / 2))
    assert c is not None
    assert c[0] - w / 2 == pytest.approx(expect_du, abs=4.0)
