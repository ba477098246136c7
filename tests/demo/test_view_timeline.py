"""The browser view's model (demo/view/timeline.py) without a browser or viser: what
the page shows at a request time, against values worked out by hand."""
from __future__ import annotations

import math

import numpy as np
import pytest

from demo.view.timeline import Guess, RequestTimeline, row_fingers, row_head, table_hit
from planner import panda
from tests.demo import view_feed


def _timeline(guesses=()):
    tl = RequestTimeline(view_feed.OBJECTS, target_id=view_feed.TARGET)
    rows, beliefs = view_feed.rows_and_beliefs()
    for r, b in zip(rows, beliefs):
        tl.add_row(r, b)
    for g in guesses:
        tl.add_guess(g)
    return tl


def _guess(oid, t, start, correct, answer_t):
    q_end = panda.HOME + np.array([0.4, 0.2, 0.0, 0.3, 0.0, -0.2, 0.1])
    times = np.array([0.0, 1.0, 2.0])
    wps = np.stack([panda.HOME, (panda.HOME + q_end) / 2, q_end])
    return Guess(oid, t, motion_start_t=start, waypoints=wps, times=times, ee_path=np.zeros((3, 3)),
                 correct=correct, answer_t=answer_t), q_end


def test_a_head_ray_meets_the_table_where_the_pitch_says():
    # Head 0.4 m above the table, looking 45 degrees down along +x: the ray lands 0.4 m ahead.
    row = {"head_x": -0.7, "head_y": 0.1, "head_z": 0.4, "head_roll": 0.0, "head_pitch": math.pi / 4,
           "head_yaw": 0.0}
    origin, d = row_head(row)
    np.testing.assert_allclose(table_hit(origin, d), [-0.3, 0.1, 0.0], atol=1e-12)
    assert table_hit(origin, -d) is None  # looking up: no hit
    assert row_head({**row, "head_z": ""}) is None  # not tracked


def test_finger_rays_only_while_pointing_and_tracked():
    row = {"left_pointing": 1, "left_tip_x": 0.0, "left_tip_y": 0.0, "left_tip_z": 0.2,
           "left_dir_x": 0.0, "left_dir_y": 0.0, "left_dir_z": -2.0,
           "right_pointing": 0, "right_tip_x": 0.0, "right_tip_y": 0.0, "right_tip_z": 0.2,
           "right_dir_x": 1.0, "right_dir_y": 0.0, "right_dir_z": 0.0}
    fingers = row_fingers(row)
    assert set(fingers) == {"left"}
    np.testing.assert_allclose(fingers["left"][1], [0, 0, -1])  # normalised
    assert row_fingers({**row, "left_tip_x": float("nan")}) == {}


def test_the_arm_follows_the_plan_then_goes_home_after_a_no_and_picks_after_a_yes():
    wrong, q_end = _guess("o01", 4.0, 4.1, False, 6.1)
    right, _ = _guess("o02", 7.0, 7.2, True, 9.2)
    tl = _timeline([wrong, right])
    np.testing.assert_allclose(tl.arm_at(4.05)[0], panda.HOME)  # planning
    q, phase, shown = tl.arm_at(5.1)  # 1 s into the motion: the middle waypoint
    np.testing.assert_allclose(q, (panda.HOME + q_end) / 2)
    assert phase == "preview of o01" and shown is wrong
    np.testing.assert_allclose(tl.arm_at(5.6)[0], panda.HOME + 0.75 * (q_end - panda.HOME))
    np.testing.assert_allclose(tl.arm_at(6.1)[0], panda.HOME)  # "no": home
    np.testing.assert_allclose(tl.arm_at(9.7)[0], panda.HOME + 0.25 * (q_end - panda.HOME))  # picking, 0.5 s in
    q, phase, _ = tl.arm_at(30.0)
    np.testing.assert_allclose(q, q_end)  # stays at the grasp
    assert phase == "executing the pick of o02"
    assert tl.end_t == pytest.approx(11.75)  # the last row (the pick ends at 11.2)


def test_marks_name_guesses_answers_and_exclusions_in_time_order():
    wrong, _ = _guess("o01", 4.0, 4.1, False, 6.1)
    tl = _timeline([wrong])
    tl.exclude("o01", 4.0)
    assert [(e.t, e.kind) for e in tl.events()] == [(4.0, "guess"), (4.0, "exclusion"), (6.1, "answer")]
    assert tl.slider_marks() == ((4.0, "1: o01 (voluntary) · o01 excluded"), (6.1, "no"))
    assert tl.excluded_at(3.9) == () and tl.excluded_at(4.0) == ("o01",)


def test_a_frame_shows_the_row_in_force_and_recent_fixations():
    tl = _timeline()
    f = tl.frame(2.6)  # rows every 0.25 s: row 10 (t = 2.5) is in force
    assert f.row == 10
    rows, beliefs = view_feed.rows_and_beliefs()
    np.testing.assert_array_equal(f.belief, beliefs[10])
    assert f.speech == rows[10]["speech_text"]
    # Fixation rows (k % 4 != 0) within the last 3 s: t in [-0.4, 2.6] -> rows 1..10 less 4 and 8.
    assert len(f.fixations) == 8
    np.testing.assert_allclose(f.fixations[:, 2], 0.0, atol=1e-12)
    before = tl.frame(-1.0)
    assert before.row == -1 and np.allclose(before.belief, 0.25)


def test_bad_updates_are_refused_with_the_reason():
    tl = _timeline()
    with pytest.raises(ValueError, match="before the previous row"):
        tl.add_row({"t": 0.0}, np.full(4, 0.25))
    with pytest.raises(ValueError, match="3 values for 4 objects"):
        tl.add_row({"t": 99.0}, np.full(3, 1 / 3))
    with pytest.raises(ValueError, match="'o99' is not in the scene"):
        tl.add_guess(Guess("o99", 1.0))
    with pytest.raises(ValueError, match="no unanswered guess"):
        tl.answer("o00", True, 1.0)
