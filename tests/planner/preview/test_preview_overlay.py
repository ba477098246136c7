"""The heads-up overlay (planner/preview/overlay.py): the belief bars mark the
threshold the decision used, read back from the pixels of real renders."""
from __future__ import annotations

import pytest

from fusion.config import DEFAULT_THRESHOLD
from planner import preview as pv
from tests.planner.preview.pixels import SMALL, threshold_marks


@pytest.mark.parametrize("camera", ["first_person", "overview"])
def test_belief_bars_mark_the_decision_threshold(stage, rows, camera):
    a, b, c = (rows[i]["object_id"] for i in (6, 3, 7))
    beliefs = {a: 0.62, b: 0.21, c: 0.05}
    kw = dict(guess_id=a, target_id=b, beliefs=beliefs, camera=camera, size=SMALL)
    bar_px = 120 * SMALL[0] / 640  # the bar's length at this width (laid out at 120 px for 640)
    for threshold in (0.7, 0.85):
        marks = threshold_marks(pv.render_preview(stage, threshold=threshold, **kw))
        assert len(marks) == len(beliefs)  # one mark per bar
        for m in marks:
            assert m == pytest.approx(threshold, abs=1.0 / bar_px), marks
    # The default is the filter's.
    assert threshold_marks(pv.render_preview(stage, **kw))[0] == pytest.approx(DEFAULT_THRESHOLD, abs=1.0 / bar_px)


def test_no_beliefs_no_bars(stage):
    img = pv.render_preview(stage, guess_id=None, target_id=None, beliefs=None, size=SMALL)
    assert threshold_marks(img) == []


def test_threshold_must_be_a_probability(stage):
    for bad in (0.0, 1.5, float("nan")):
        with pytest.raises(ValueError, match="threshold"):
            pv.render_preview(stage, guess_id=None, target_id=None, size=(32, 24), threshold=bad)
