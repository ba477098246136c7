"""The planned motion in a still (plan_sampling.py, markers.place_ghosts, the path
line): ghost hands where the world's own forward kinematics puts them, tinted as
the style says, and the end-effector path along its projection."""
from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np

from planner import preview as pv
from tests.planner.preview.pixels import SMALL, diff_mask, near

KW = dict(guess_id=None, target_id=None, camera="overview", size=SMALL, show_overlays=False)


def test_ghost_arms_stand_along_the_end_effector_path(stage, world, plan):
    cam = pv.overview_camera(SMALL)
    kw = dict(KW, plan=plan, show_path=False)
    none = pv.render_preview(stage, n_ghosts=0, **kw)
    ghosts = pv.render_preview(stage, n_ghosts=4, **kw)
    mask = diff_mask(ghosts, none)
    # Where the ghosts' hands are, by the world's own forward kinematics.
    q = pv.configurations_along(plan, pv.path_fractions(4))
    hands = pv.project(cam, world.ee_positions(q))
    for uv in hands:
        assert near(mask, uv, 6) > 5, f"no ghost pixels near the hand at {uv}"
    # The ghosts are tinted like the hologram (blue-cyan): B > R where they are.
    assert np.mean(ghosts[mask][:, 2].astype(int) - ghosts[mask][:, 0]) > 10
    # Nothing changes far from the arm (the participant's side of the table).
    far = pv.project(cam, [-0.45, 0.0, 0.0])[0]
    assert near(mask, far, 25) == 0
    # With the ghosts at the start of the path only, the goal's hand shows nothing.
    start_only = SimpleNamespace(waypoints=plan.waypoints[:1], times=plan.times[:1], ee_path=plan.ee_path[:1])
    img = pv.render_preview(stage, n_ghosts=4, **{**kw, "plan": start_only})
    assert near(diff_mask(img, none), hands[-1], 6) == 0


def test_ghost_arms_follow_the_style(stage, plan):
    kw = dict(KW, plan=plan, show_path=False)
    none = pv.render_preview(stage, n_ghosts=0, **kw)
    red = dataclasses.replace(pv.DEFAULT_STYLE, ghost_rgb=(255, 40, 40))
    img = pv.render_preview(stage, n_ghosts=4, style=red, **kw)
    mask = diff_mask(img, none)
    assert mask.sum() > 200
    assert np.mean(img[mask][:, 0].astype(int) - img[mask][:, 2]) > 10  # red now: R > B
    # Opacity from the style too: invisible ghosts change nothing; and the default tint comes back.
    clear = dataclasses.replace(pv.DEFAULT_STYLE, ghost_alpha=(0.0, 0.0))
    np.testing.assert_array_equal(pv.render_preview(stage, n_ghosts=4, style=clear, **kw), none)
    again = pv.render_preview(stage, n_ghosts=4, **kw)
    assert np.mean(again[mask][:, 2].astype(int) - again[mask][:, 0]) > 10


def test_end_effector_path_is_drawn_along_its_projection(stage, plan):
    cam = pv.overview_camera(SMALL)
    kw = dict(KW, plan=plan, n_ghosts=0)
    line = pv.render_preview(stage, show_path=True, **kw)
    mask = diff_mask(line, pv.render_preview(stage, show_path=False, **kw))
    uv = pv.project(cam, plan.ee_path)
    dense = np.concatenate([np.linspace(a, b, 10, endpoint=False) for a, b in zip(uv[:-1], uv[1:])])
    vs, us = np.nonzero(mask)
    d = np.min(np.hypot(us[:, None] + 0.5 - dense[None, :, 0], vs[:, None] + 0.5 - dense[None, :, 1]), axis=1)
    assert np.mean(d < 3.5) > 0.97  # the changed pixels hug the projected path (line + antialiasing)
    covered = [near(mask, q, 2.0) > 0 for q in dense[::3]]
    assert np.mean(covered) > 0.95  # and the path is drawn all along
