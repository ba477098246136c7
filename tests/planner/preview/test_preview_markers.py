"""The white cylinder and the orange ring (planner/preview/markers.py), located by
differencing real renders with and without them, against projections computed here."""
from __future__ import annotations

import numpy as np
import pytest

from planner import preview as pv
from planner.preview.markers import CYLINDER_EXTRA_HEIGHT, CYLINDER_GAP, RING_GAP, RING_LIFT, RING_WIDTH
from robot_assets import catalog
from tests.planner.preview.pixels import SMALL, diff_mask, hsv


def test_white_cylinder_marks_the_guess(stage, rows):
    base = pv.render_preview(stage, guess_id=None, target_id=None, camera="overview", size=SMALL,
                             show_overlays=False)
    cam = pv.overview_camera(SMALL)
    seen = []
    for row in (rows[2], rows[11]):
        oid = row["object_id"]
        img = pv.render_preview(stage, guess_id=oid, target_id=None, camera="overview", size=SMALL,
                                show_overlays=False)
        mask = diff_mask(img, base)
        assert mask.sum() > 30
        geo = catalog.geometry(row["shape"], row["size"])
        height = geo.height + catalog.STUD_HEIGHT + CYLINDER_EXTRA_HEIGHT
        uv = pv.project(cam, [row["x"], row["y"], 0.5 * height])[0]
        vs, us = np.nonzero(mask)
        assert np.hypot(us.mean() + 0.5 - uv[0], vs.mean() + 0.5 - uv[1]) < 5.0
        # Every changed pixel lies within the projected bounding box of the cylinder.
        rad = geo.footprint_radius + CYLINDER_GAP
        corners = np.array([[row["x"] + sx * rad, row["y"] + sy * rad, z]
                            for sx in (-1, 1) for sy in (-1, 1) for z in (0.0, height)])
        box = pv.project(cam, corners)
        assert us.min() + 0.5 >= box[:, 0].min() - 2 and us.max() + 0.5 <= box[:, 0].max() + 2
        assert vs.min() + 0.5 >= box[:, 1].min() - 2 and vs.max() + 0.5 <= box[:, 1].max() + 2
        # ... and it is whiter there: less saturated, and its darkest channel is lifted.
        assert hsv(img)[mask][:, 1].mean() < hsv(base)[mask][:, 1].mean() - 20
        assert img[mask].min(axis=1).mean() > base[mask].min(axis=1).astype(float).mean() + 30
        seen.append(uv)
    assert np.hypot(*(seen[0] - seen[1])) > 20  # two guesses, two places


def test_orange_ring_surrounds_the_target(stage, rows):
    row = rows[9]
    oid = row["object_id"]
    # Straight down from 0.8 m: the ring is a circle around the block's projection.
    cam = pv.Camera(eye=(row["x"], row["y"], 0.8), target=(row["x"], row["y"], 0.0), up=(1.0, 0.0, 0.0),
                    fov_y_deg=30.0, width=240, height=240)
    base = pv.render_preview(stage, guess_id=None, target_id=None, camera=cam, show_overlays=False)
    img = pv.render_preview(stage, guess_id=None, target_id=oid, camera=cam, show_overlays=False)
    mask = diff_mask(img, base)
    vs, us = np.nonzero(mask)
    uv = pv.project(cam, [row["x"], row["y"], 0.0])[0]
    assert np.hypot(us.mean() + 0.5 - uv[0], vs.mean() + 0.5 - uv[1]) < 2.0
    r_mid = catalog.geometry(row["shape"], row["size"]).footprint_radius + RING_GAP + 0.5 * RING_WIDTH
    dist = np.hypot(us + 0.5 - uv[0], vs + 0.5 - uv[1])
    assert np.median(dist) == pytest.approx(cam.focal_px * r_mid / (0.8 - RING_LIFT), rel=0.1)
    hue = hsv(img)[mask][:, 0]
    assert np.mean((hue > 8) & (hue < 20)) > 0.9  # orange (OpenCV hue 0-180)
    # From the participant's head the ring is still around the target's projection.
    head = pv.nominal_head_pose((0.0, 0.0, 0.0))
    a = pv.render_preview(stage, guess_id=None, target_id=None, head_pose=head, size=SMALL, show_overlays=False)
    b = pv.render_preview(stage, guess_id=None, target_id=oid, head_pose=head, size=SMALL, show_overlays=False)
    mask = diff_mask(a, b)
    vs, us = np.nonzero(mask)
    uv = pv.project(pv.make_camera("first_person", head_pose=head, size=SMALL), [row["x"], row["y"], 0.0])[0]
    assert us.min() < uv[0] < us.max() and vs.min() < uv[1] < vs.max()
    assert np.hypot(us.mean() + 0.5 - uv[0], vs.mean() + 0.5 - uv[1]) < 6.0
