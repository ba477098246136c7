"""Keyword classification, incremental hypotheses and the unigram model."""
from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from fusion.filter.keywords import KeywordClassifier, UnigramModel, hypothesis_changes

SCENE = KeywordClassifier.for_scene(["red", "blue", "red"], ["brick", "cylinder", "brick"], ["small", "large", "small"])


def test_classification_uses_scene_values_and_synonyms():
    assert SCENE.classify("red").cls == "attribute"
    assert SCENE.classify("little").canonical == "small"  # synonym of a scene value
    assert SCENE.classify("round").kind == "shape"
    assert SCENE.classify("green").cls == "other"  # not in this scene
    assert SCENE.classify("square").cls == "other"  # synonym of cube, which the scene lacks
    assert SCENE.classify("that").cls == "deictic"
    assert SCENE.classify("please").cls == "other"


def test_each_word_scored_once_and_revisions_retracted():
    texts = ["", "give", "give me the", "give me the red", "give me the red", "give me the read small",
             "give me the red small", "give me the red small red"]
    added, removed = hypothesis_changes(texts, SCENE)
    flat_added = [dict(a) for a in added]
    assert flat_added[3] == {("colour", "red"): 1}
    assert flat_added[4] == {}  # same hypothesis again: nothing new
    # "red" revised to "read": retracted; "small" added
    assert dict(removed[5]) == {("colour", "red"): 1}
    assert flat_added[5] == {("size", "small"): 1}
    assert flat_added[6] == {("colour", "red"): 1}  # revised back
    assert flat_added[7] == {("colour", "red"): 1}  # said a second time: a second word
    total = Counter()
    for a, r in zip(added, removed):
        total += a
        total -= r
    assert total == SCENE.attribute_tokens(texts[-1])


def test_unigram_matches_hand_computation():
    # Two training requests: target red/brick/small said "red red small"; target blue/cylinder/large said "blue".
    reqs = [
        (Counter({("colour", "red"): 2, ("size", "small"): 1}), {"colour": "red", "shape": "brick", "size": "small"}),
        (Counter({("colour", "blue"): 1}), {"colour": "blue", "shape": "cylinder", "size": "large"}),
    ]
    m = UnigramModel(smoothing=1.0).fit(reqs)
    values = np.array(["red", "blue"], dtype=object)
    # colour vocabulary {red, blue}: p(red | red) = (2 + 1) / (2 + 2), p(red | blue) = (0 + 1) / (1 + 2)
    np.testing.assert_allclose(np.exp(m.log_prob("colour", "red", values)), [3 / 4, 1 / 3])
    sizes = np.array(["small", "large"], dtype=object)
    np.testing.assert_allclose(np.exp(m.log_prob("size", "small", sizes)), [2 / 3, 1 / 2])


def test_unigram_without_smoothing_gives_zero_likelihoods():
    reqs = [(Counter({("colour", "red"): 1}), {"colour": "red", "shape": "brick", "size": "small"})]
    m = UnigramModel(smoothing=0.0).fit(reqs)
    lp = m.log_prob("colour", "red", np.array(["red", "blue"], dtype=object))
    assert lp[0] == 0.0 and lp[1] == -np.inf


def test_negative_smoothing_refused():
    with pytest.raises(ValueError, match="smoothing"):
        UnigramModel(smoothing=-1).fit([])
