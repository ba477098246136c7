"""Edge cases of the live filter on real rows: tracking loss, every modality
missing, one object, all but one excluded, revised hypotheses, zero likelihoods."""
from __future__ import annotations

import warnings
from collections import Counter

import numpy as np
import pytest

from fusion.config import FilterConfig
from fusion.filter import bayes
from fusion.filter.belief_filter import BeliefFilter
from fusion.filter.bf_model import BFModel
from fusion.filter.calibration import Calibration, CalibrationFallbackWarning
from fusion.filter.keywords import UnigramModel
from tests.fusion.filter_reference import transition_matrix

OBJECTS = [
    {"object_id": "a", "x": 0.0, "y": 0.1, "z": 0.015, "colour": "red", "shape": "brick", "size": "small"},
    {"object_id": "b", "x": 0.0, "y": -0.1, "z": 0.015, "colour": "red", "shape": "brick", "size": "small"},
    {"object_id": "c", "x": 0.1, "y": 0.0, "z": 0.015, "colour": "blue", "shape": "cube", "size": "large"},
]


def _model(smoothing=1.0):
    m = BFModel(FilterConfig(unigram_smoothing=smoothing))
    m.precision_ = {"head": np.array([20.0, 20.0]), "left": np.array([10.0, 10.0]), "right": np.array([10.0, 10.0])}
    reqs = [(Counter({("colour", "red"): 1}), {"colour": "red", "shape": "brick", "size": "small"}),
            (Counter({("colour", "blue"): 1}), {"colour": "blue", "shape": "cube", "size": "large"})]
    m.unigram_ = UnigramModel(smoothing).fit(reqs)
    return m


def _calibration():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationFallbackWarning)  # no calibration data: geometry, on purpose
        return Calibration().fit(None, "p")


def _look_at(x, y, head=(-0.7, 0.0, 0.4)):
    dx, dy, dz = x - head[0], y - head[1], -head[2]
    yaw = np.arctan2(dy, dx)
    pitch = np.arctan2(-dz, np.hypot(dx, dy))
    return {"head_x": head[0], "head_y": head[1], "head_z": head[2], "head_roll": 0.0, "head_pitch": pitch,
            "head_yaw": yaw, "head_fixation": 1}


def _row(t, text="", **sensors):
    row = {"t": t, "speech_text": text, "speaking": 1 if text else 0, "left_pointing": 0, "right_pointing": 0}
    row.update(sensors)
    return row


def test_tracking_loss_and_all_modalities_missing_only_apply_the_transition():
    f = BeliefFilter(OBJECTS, _model(), _calibration()).reset()
    b0 = f.step(_row(0.0, **_look_at(0.0, 0.1)))
    b1 = f.step(_row(1.0))  # everything empty: the held head look of row 0 counts, nothing new
    assert b1[0] > b1[1]
    rate = bayes.switch_rate(f.config.stay_prob, 3)
    b2 = f.step(_row(2.0))  # row 1 held nothing: a pure time update
    want = transition_matrix(1.0, rate, np.ones(3, bool)) @ b1
    np.testing.assert_allclose(b2, want, atol=1e-12)
    assert np.isfinite(b0).all()


def test_one_object_is_certain_from_the_start():
    f = BeliefFilter(OBJECTS[:1], _model(), _calibration()).reset()
    assert f.step(_row(0.0))[0] == 1.0
    assert f.step(_row(3.0, "red", **_look_at(0.5, 0.5)))[0] == 1.0
    assert f.decision() == ("a", 1.0) and f.decision(threshold=1.0) == ("a", 1.0)


def test_all_but_one_excluded_leaves_certainty_on_the_last():
    f = BeliefFilter(OBJECTS, _model(), _calibration()).reset()
    f.step(_row(0.0, **_look_at(0.0, 0.1)))
    f.exclude("a")
    f.exclude("c")
    for t in (1.0, 2.0, 3.0):
        b = f.step(_row(t, "red", **_look_at(0.0, 0.1)))
        np.testing.assert_array_equal(b, [0.0, 1.0, 0.0])
    assert f.forced() == ("b", 1.0)
    f.exclude("b")  # no candidate left: no forced guess, and no belief
    assert f.forced() is None and f.decision() is None and (f.belief == 0).all()


def test_revised_hypothesis_retracts_the_word():
    f = BeliefFilter(OBJECTS, _model(), _calibration()).reset()
    b_red = f.step(_row(0.0, "the blue"))
    b_rev = f.step(_row(0.0, "the blew"))  # recogniser revised "blue" away; no time passed
    np.testing.assert_allclose(b_rev, np.full(3, 1 / 3), atol=1e-12)
    # closed form: p(blue | blue) = (1 + 1) / (1 + 2), p(blue | red) = (0 + 1) / (1 + 2)
    np.testing.assert_allclose(b_red, [0.25, 0.25, 0.5], atol=1e-12)


def test_zero_likelihood_for_every_object_keeps_the_belief():
    m = _model(smoothing=0.0)  # unsmoothed: "green" was never said for any value -> p = 0 for all
    m.unigram_.counts_["colour"][("green", "green")] = 1
    f = BeliefFilter(OBJECTS, m, _calibration()).reset()
    b0 = f.step(_row(0.0, "the red"))
    assert b0[2] == 0.0  # "red" impossible for the blue cube without smoothing
    b1 = f.step(_row(0.0, "the red green"))
    np.testing.assert_allclose(b1, b0)
    assert not np.isnan(b1).any()


def test_step_refuses_time_going_backwards():
    f = BeliefFilter(OBJECTS, _model(), _calibration()).reset()
    f.step(_row(1.0))
    with pytest.raises(ValueError, match="before the previous row"):
        f.step(_row(0.5))
