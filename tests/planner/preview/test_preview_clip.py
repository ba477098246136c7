"""The clip of a planned pick (planner/preview/clip.py): each frame shows the arm at
its own time, as a still of the world's arm there does."""
from __future__ import annotations

import cv2
import numpy as np
import pybullet as p

from planner import preview as pv
from tests.planner.preview.pixels import SMALL, near


def _hand_positions(world, qs):
    """World positions of the Panda's hand body (wider than the grasp point between the fingertips)."""
    keep = world.arm_configuration()
    link = world.link_index["panda_hand"]
    out = []
    try:
        for q in qs:
            world.set_arm(q)
            out.append(p.getLinkState(world.robot, link, computeForwardKinematics=True,
                                      physicsClientId=world.client)[4])
    finally:
        world.set_arm(keep)
    return np.array(out)


def test_clip_frames_move_along_the_trajectory(stage, world, plan, tmp_path):
    n = 10
    path = pv.render_clip(stage, plan, tmp_path / "pick.mp4", frames=n, camera="overview", size=SMALL,
                          guess_id=None)
    assert path.suffix == ".mp4" and path.is_file()
    assert [f.name for f in tmp_path.iterdir()] == ["pick.mp4"]  # written beside, then renamed
    frames = pv.read_clip(path)
    assert len(frames) == n and frames[0].shape == (SMALL[1], SMALL[0], 3)
    # The hand at each frame's time, interpolated here and by the world's forward kinematics.
    t = np.linspace(plan.times[0], plan.times[-1], n)
    q = np.stack([np.interp(t, plan.times, plan.waypoints[:, j]) for j in range(7)], axis=1)
    cam = pv.overview_camera(SMALL)
    hands = pv.project(cam, _hand_positions(world, q))
    grey = [cv2.GaussianBlur(cv2.cvtColor(f, cv2.COLOR_RGB2GRAY), (3, 3), 0).astype(int) for f in frames]
    moving = [i for i in range(1, n) if np.hypot(*(hands[i] - hands[0])) > 30]
    assert len(moving) >= 3
    # Pixels change where the hand went (unless it passed in front of the white arm's own start pose).
    hits = [near(np.abs(grey[i] - grey[0]) > 40, hands[i], 8) > 3 for i in moving]
    assert np.mean(hits) >= 0.6, hits
    early = np.abs(grey[1] - grey[0]) > 40
    assert np.hypot(*(hands[-1] - hands[1])) > 30 and near(early, hands[-1], 8) == 0  # not there yet
    # Each frame is the arm at its own time: it matches a still of the world's arm there best.
    keep = world.arm_configuration()
    stills = []
    try:
        for qi in q:
            world.set_arm(qi)
            stills.append(pv.render_preview(stage, guess_id=None, target_id=None, camera="overview", size=SMALL,
                                            show_overlays=False))
    finally:
        world.set_arm(keep)
    for i in (0, 3, 6, 9):
        scores = [cv2.PSNR(frames[i], still) for still in stills]
        assert int(np.argmax(scores)) == i, scores
    # A GIF is written (and read back) when asked for.
    gif = pv.write_clip(frames[:3], tmp_path / "pick.gif")
    assert gif.suffix == ".gif" and len(pv.read_clip(gif)) == 3


def test_a_clip_frame_is_composited_like_the_still(stage, world, rows, plan):
    """The clip's first frame (arm at the plan's start, which is where the world's arm is)
    equals the still of the same content wherever the two are meant to agree: all but
    the legend, the caption and the ghosts, which only the still has."""
    world.set_arm(plan.waypoints[0])
    head = pv.nominal_head_pose()
    kw = dict(camera="overview", head_pose=head, size=SMALL, guess_id=rows[6]["object_id"],
              target_id=rows[3]["object_id"], beliefs={rows[6]["object_id"]: 0.7, rows[3]["object_id"]: 0.2},
              speech_text="the green one", threshold=0.6)
    (_, frame), = pv.clip_frames(stage, plan, frames=1, **kw)
    still = pv.render_preview(stage, plan=plan, n_ghosts=0, **kw)
    differ = np.any(frame != still, axis=2)
    h, w = differ.shape
    legend = np.zeros_like(differ)
    legend[: h // 4, w // 2:] = True  # top right
    caption = np.zeros_like(differ)
    caption[h - h // 8:, : w // 3] = True  # bottom left
    assert not np.any(differ & ~legend & ~caption), np.argwhere(differ & ~legend & ~caption)[:5]
    assert differ[legend].any()  # "planned motion" is in the still's legend only
    world.set_arm(world.home)
