"""Spatial language (BF+TP+SL): the speaker's viewpoint, a meaning learned from the
data rather than a fixed rule, and the batched (numba and numpy), live and
reference paths agreeing on simulated requests with true spatial phrases."""
from __future__ import annotations

import re
import warnings
from collections import Counter

import numpy as np
import pytest

from demo.loop.fitting import live_filter
from demo.participants.simulate import simulate
from demo.participants.simulation_config import SimulationConfig, SpeechConfig
from demo.participants.utterances import true_relations
from fusion.config import FilterConfig
from fusion.evaluation.folds import fold_batches, prepare
from fusion.filter import replay_kernel
from fusion.filter.belief_filter import BeliefFilter
from fusion.filter.bf_model import BFModel
from fusion.filter.calibration import Calibration, CalibrationConfig
from fusion.filter.keywords import KeywordClassifier, UnigramModel
from fusion.filter.replay import replay
from fusion.filter.spatial_language import RELATIONS, SpatialLanguageModel, phrase_bins, phrase_table
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary, VocabularyError
from fusion.temporal.tp_model import TemporalPriorWarning, TPModel
from tests.fusion.filter_reference import reference_replay

PHRASES = phrase_table(DEFAULT_VOCABULARY.spatial)


def _scene(xy, colours=None):
    n = len(xy)
    attributes = {"colour": np.array(colours or ["red"] * n, object), "shape": np.array(["cube"] * n, object),
                  "size": np.array(["small"] * n, object)}
    lookup = DEFAULT_VOCABULARY.lookup({k: set(v) for k, v in attributes.items()})
    return np.asarray(xy, float), attributes, lookup


def _evidence(model, text, xy, attributes, lookup, previous=None):
    return model.evidence(phrase_bins(text, PHRASES, lookup, xy, attributes, previous), len(xy))


def test_relations_are_the_speakers_who_stands_at_minus_x_with_their_left_at_plus_y():
    # Nothing learned (the documented prior): "left" is +y, "closer to me" is -x.
    model = SpatialLanguageModel().fit([])
    xy, att, lookup = _scene([[0.0, 0.25], [0.0, -0.25], [0.2, 0.0], [-0.2, 0.0]])
    left = _evidence(model, "the one on the left", xy, att, lookup)
    right = _evidence(model, "the one on the right", xy, att, lookup)
    near = _evidence(model, "the one closer to me", xy, att, lookup)
    far = _evidence(model, "the one near the robot", xy, att, lookup)
    assert left[0] > left[1] + 1.0 and right[1] > right[0] + 1.0
    assert near[3] > near[2] + 1.0 and far[2] > far[3] + 1.0
    # The simulated people speak from the same viewpoint.
    rows = [{"x": x, "y": y, "colour": "red", "shape": "cube", "size": "small"} for x, y in xy]
    assert "left" in true_relations(rows, 0, None, {"colour"})["relative"]
    assert "near" in true_relations(rows, 3, None, {"colour"})["relative"]


def _lab(rule, n_requests=300, seed=0):
    """Training requests of a lab whose people say 'the one on the left' for the
    target ``rule`` picks in random 16-object scenes."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_requests):
        xy, att, lookup = _scene(rng.uniform(-0.3, 0.3, (16, 2)))
        said = phrase_bins("the one on the left", PHRASES, lookup, xy, att, None)
        out.append((said, rule(rng, xy)))
    return out


def test_the_meaning_is_learned_from_the_training_people_not_a_fixed_rule():
    xy, att, lookup = _scene([[0.0, 0.25], [0.0, -0.25], [0.1, 0.05], [-0.1, -0.05]])
    # A lab whose people mean the robot's left (-y): the learned meaning follows them.
    robot_left = SpatialLanguageModel().fit(_lab(lambda rng, p: int(np.argmin(p[:, 1]))))
    ev = _evidence(robot_left, "the one on the left", xy, att, lookup)
    assert ev[1] > ev[0] + 2.0
    # A lab whose phrase says nothing about the target: it moves nobody.
    unrelated = SpatialLanguageModel().fit(_lab(lambda rng, p: int(rng.integers(len(p)))))
    ev = _evidence(unrelated, "the one on the left", xy, att, lookup)
    assert np.ptp(ev) < 0.5
    assert unrelated.n_said_[RELATIONS.index("left")] == 300


def test_the_rank_among_the_allowed_objects_is_learned_the_leftmost_of_the_red_ones():
    # People who mean "the leftmost of the ones I named".
    rng = np.random.default_rng(1)
    requests = []
    for _ in range(300):
        xy = rng.uniform(-0.3, 0.3, (16, 2))
        colours = ["blue"] * 16
        reds = rng.choice(16, 2, replace=False)
        for i in reds:
            colours[i] = "red"
        xy_, att, lookup = _scene(xy, colours)
        said = phrase_bins("the red one on the left", PHRASES, lookup, xy_, att, None)
        requests.append((said, int(reds[np.argmax(xy[reds, 1])])))
    model = SpatialLanguageModel().fit(requests)
    xy, att, lookup = _scene([[0.0, -0.05], [0.0, -0.25], [0.0, 0.25], [0.1, 0.2]], ["red", "red", "blue", "blue"])
    ev = _evidence(model, "the red one on the left", xy, att, lookup)
    assert ev[0] > ev[1] + 1.0  # the left one of the two reds, though right of centre


def test_the_blue_of_next_to_the_blue_one_names_the_neighbour_not_the_target():
    xy, att, lookup = _scene([[0.0, 0.2], [0.0, -0.2], [0.0, 0.05], [0.3, -0.2]], ["red", "red", "blue", "green"])
    said = dict(phrase_bins("the red one next to the blue one", PHRASES, lookup, xy, att, None))
    assert set(said) == {"next"}
    assert said["next"][0] % 3 == 2 and said["next"][1] % 3 == 0  # nearest to the blue one among the reds


def test_vocabulary_file_adds_spatial_phrases(tmp_path):
    f = tmp_path / "words.txt"
    f.write_text("spatial: left = port side, on my left\n")
    voc = Vocabulary.from_file(f)
    assert phrase_table(voc.spatial)[("port", "side")] == "left"
    assert voc.fingerprint() != DEFAULT_VOCABULARY.fingerprint()
    f.write_text("spatial: right = left\n")
    with pytest.raises(VocabularyError, match="words.txt:1: 'left' already says 'left'"):
        Vocabulary.from_file(f)
    f.write_text("spatial: up = on top\n")
    with pytest.raises(VocabularyError, match="words.txt:1: expected 'spatial: RELATION"):
        Vocabulary.from_file(f)


@pytest.fixture(scope="module")
def spatial_study():
    cfg = SimulationConfig(participants=3, requests=5, speech=SpeechConfig(spatial_share=1.0))
    ds, truth = simulate(cfg, seed=3)
    return ds, prepare(ds, FilterConfig())


def test_bf_tp_sl_is_bf_tp_plus_the_spatial_language_evidence(spatial_study):
    ds, prep = spatial_study
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TemporalPriorWarning)
        batches = fold_batches(prep, 0, ("bf+tp", "bf+tp+sl"), FilterConfig())
    bf = BFModel(FilterConfig()).fit_statistics(prep.bf_statistics(FilterConfig()), 0)
    extra = bf.language_evidence(prep.parts[0])
    assert np.abs(extra).max() > 0.5, "the spatial phrases must move the belief here"
    np.testing.assert_allclose(batches["bf+tp+sl"].disc, batches["bf+tp"].disc + extra, atol=1e-12)


def test_batched_numba_numpy_live_and_reference_paths_agree(spatial_study, monkeypatch):
    ds, prep = spatial_study
    part = prep.parts[0]
    bf = BFModel(FilterConfig()).fit_statistics(prep.bf_statistics(FilterConfig()), 0)
    batch = bf.batch([part], [bf.language_evidence(part)])
    _, beliefs = replay(batch, threshold=2.0, record_beliefs=True)
    monkeypatch.setattr(replay_kernel, "available", lambda: False)
    _, numpy_beliefs = replay(batch, threshold=2.0, record_beliefs=True)
    np.testing.assert_allclose(numpy_beliefs, beliefs, atol=1e-12)
    ref, _ = reference_replay(batch, 2.0)
    np.testing.assert_allclose(ref, beliefs, atol=1e-9)
    # the live filter, row by row, told the previous request's target
    pid = part.participant_id
    objs = [ds.objects_of(pid).row(i) for i in range(part.n_objects)]
    live = BeliefFilter(objs, bf, Calibration(CalibrationConfig()).fit(ds.calibration_of(pid), pid), language=True)
    for r, k in enumerate(ds.requests.of_participant(pid)):
        live.reset(previous_target=None if r == 0 else part.object_ids[part.target[r - 1]])
        tab = ds.request_rows(k)
        a = part.offsets[r]
        for j in range(len(tab)):
            np.testing.assert_allclose(live.step(tab.row(j)), beliefs[a + j], atol=1e-9)


def test_the_same_as_before_is_the_previous_requests_target():
    model = SpatialLanguageModel().fit([])
    xy, att, lookup = _scene([[0.0, 0.2], [0.0, -0.2], [0.2, 0.0]])
    ev = _evidence(model, "the same one again", xy, att, lookup, previous=2)
    assert ev[2] > max(ev[0], ev[1]) + 1.0
    assert not _evidence(model, "the same one again", xy, att, lookup, previous=None).any()


def test_the_live_filter_builder_scores_spatial_language_for_bf_tp_sl_only(spatial_study):
    ds, prep = spatial_study
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TemporalPriorWarning)
        tp = TPModel(FilterConfig()).fit_statistics(prep.bf_statistics(FilterConfig()), prep.timing_statistics(), 0)
    pid = prep.parts[0].participant_id
    objs = [ds.objects_of(pid).row(i) for i in range(prep.parts[0].n_objects)]
    cal = Calibration(CalibrationConfig()).fit(ds.calibration_of(pid), pid)
    assert live_filter(objs, tp, cal, "bf+tp+sl").language
    assert not live_filter(objs, tp, cal, "bf+tp").language


def test_a_landmarks_words_are_not_the_targets():
    scene = {"colour": ["red", "green", "blue"], "shape": ["cube"], "size": ["small"]}
    words = KeywordClassifier(scene)
    assert words.attribute_tokens("the green one next to the blue one") == Counter({("colour", "green"): 1,
                                                                                   ("colour", "blue"): 1})
    assert words.own_tokens("the green one next to the blue one") == Counter({("colour", "green"): 1})
    assert words.own_tokens("the small one between the red and the green one") == Counter({("size", "small"): 1})
    assert words.own_tokens("the small one between the red one and the green one") == Counter({("size", "small"): 1})
    assert words.own_tokens("the one next to the red one and the green") == Counter({("colour", "green"): 1})
    assert words.own_tokens("the blue cube on the left") == words.attribute_tokens("the blue cube on the left")
    # the landmark's words still name the landmark: nearest to the blue one, not to the red
    xy, att, lookup = _scene([[0.0, 0.2], [0.0, -0.2], [0.0, 0.05], [0.0, -0.35]], ["green", "green", "blue", "red"])
    said = dict(phrase_bins("the green one next to the blue one", PHRASES, lookup, xy, att, None))
    assert said["next"][0] % 3 == 2 and said["next"][1] % 3 == 0


# The simulated people's landmark phrase, also while it is being said ("next to the red", then "... one").
LANDMARK = re.compile(r"\bnext to the \w+( one\b|$)")


def test_bf_tp_sl_does_not_score_the_landmarks_colour_for_the_target(spatial_study):
    # The reference: every word but "next to the X one" scored by the unigram fitted
    # on the targets' words with those phrases cut out of the texts (a regex of the
    # simulator's wording, independent of spatial_language's span rule).
    ds, prep = spatial_study
    bf = BFModel(FilterConfig()).fit_statistics(prep.bf_statistics(FilterConfig()), 0)
    part = prep.parts[0]
    texts = part.speech_text
    assert any(LANDMARK.search(t) for t in texts), "the study must have a landmark phrase"
    words = KeywordClassifier({k: list(v) for k, v in part.attributes.items()})
    train = [(words.attribute_tokens(LANDMARK.sub(" ", p.speech_text[b - 1])), p.target_attributes(r))
             for p in prep.parts[1:] for r, b in enumerate(p.offsets[1:])]
    own = UnigramModel(FilterConfig().unigram_smoothing).fit(train)
    expected = np.zeros((len(texts), part.n_objects))
    for r in range(len(part.target)):
        before = Counter()
        for k in range(part.offsets[r], part.offsets[r + 1]):
            now = words.attribute_tokens(LANDMARK.sub(" ", texts[k]))
            for (kind, word), n in ((now - before) + Counter({t: -c for t, c in (before - now).items()})).items():
                expected[k] += n * own.log_prob(kind, word, part.attributes[kind])
            before = now
    got = bf.speech_evidence(part) + bf.language_evidence(part) - bf.relation_evidence(part)
    np.testing.assert_allclose(got, expected, atol=1e-9)
    # BF's (the paper's) speech model still scores every word
    assert np.abs(bf.speech_evidence(part) - expected).max() > 0.1
