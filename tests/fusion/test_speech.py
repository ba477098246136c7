"""Keyword classification, incremental hypotheses and the unigram model."""
from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from fusion.filter.keywords import KeywordClassifier, UnigramModel, hypothesis_changes
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary, VocabularyError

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


# ------------------------------------------------------------ words from the data


def test_the_datasets_own_values_are_attribute_words_whatever_they_are():
    """objects.csv's values are understood without any table, and a synonym group
    names whichever of its words the data use."""
    scene = KeywordClassifier.for_scene(["crimson", "teal"], ["sphere", "torus"], ["tiny", "huge"])
    for word, kind in (("crimson", "colour"), ("teal", "colour"), ("torus", "shape"), ("huge", "size")):
        k = scene.classify(word)
        assert (k.cls, k.canonical, k.kind) == ("attribute", word, kind)
    # the default groups map onto the data's words: "red" names this dataset's "crimson"
    assert scene.classify("red").canonical == "crimson" and scene.classify("scarlet").canonical == "crimson"
    assert scene.classify("ball").canonical == "sphere" and scene.classify("little").canonical == "tiny"
    assert scene.classify("big").canonical == "huge"
    assert scene.classify("blue").cls == "other"  # a colour this scene does not have


def test_a_group_holding_two_of_the_scenes_values_is_ambiguous():
    scene = KeywordClassifier.for_scene(["red"], ["cube"], ["small", "tiny"])
    assert scene.classify("small").canonical == "small" and scene.classify("tiny").canonical == "tiny"
    assert scene.classify("little").cls == "other"  # small or tiny? not guessed


def _write(tmp_path, text):
    path = tmp_path / "words.txt"
    path.write_text(text, encoding="utf-8")
    return path


def test_a_vocabulary_file_extends_the_default_table(tmp_path):
    path = _write(tmp_path, "# my words\n\ncolour: red cherry   # joins red\nsize: teeny wee\ncolour: cherry rusty\n"
                            "size: small teeny\ndeictic: yonder\n")
    voc = Vocabulary.from_file(path)
    scene = KeywordClassifier.for_scene(["red", "blue"], ["cube"], ["small", "large"], vocabulary=voc)
    for word in ("cherry", "rusty", "crimson", "teeny", "wee"):  # merged groups, chained through shared words
        assert scene.classify(word).cls == "attribute", word
    assert scene.classify("rusty").canonical == "red" and scene.classify("wee").canonical == "small"
    assert scene.classify("yonder").cls == "deictic" and scene.classify("this").cls == "deictic"
    # the default table alone knows none of them
    default = KeywordClassifier.for_scene(["red", "blue"], ["cube"], ["small", "large"])
    assert all(default.classify(w).cls == "other" for w in ("cherry", "rusty", "teeny", "wee", "yonder"))
    assert voc.fingerprint() != DEFAULT_VOCABULARY.fingerprint()


@pytest.mark.parametrize("text, line, message", [
    ("colour red cherry\n", 1, "expected 'KIND: WORD WORD ...'"),
    ("\nflavour: sweet\n", 2, "unknown kind 'flavour'"),
    ("size:\n", 1, "no words after 'size:'"),
    ("colour: Cherry\n", 1, "'Cherry': a word is lowercase"),
    ("shape: red\n", 1, "'red' is already a colour word (the default table)"),
    ("size: wee\ncolour: wee\n", 2, "'wee' is already a size word"),
    ("colour: this\n", 1, "'this' is already a deictic word (the default table)"),
    ("deictic: round\n", 1, "'round' is already a shape word (the default table)"),
])
def test_vocabulary_file_errors_name_the_file_and_line(tmp_path, text, line, message):
    path = _write(tmp_path, text)
    with pytest.raises(VocabularyError) as exc:
        Vocabulary.from_file(path)
    assert str(exc.value).startswith(f"{path}:{line}: ") and message in str(exc.value)


def test_an_unreadable_vocabulary_file_is_an_error(tmp_path):
    with pytest.raises(VocabularyError, match="cannot read the vocabulary file"):
        Vocabulary.from_file(tmp_path / "missing.txt")


@pytest.mark.parametrize("command", ["evaluate", "demo", "render", "patterns", "view"])
def test_every_command_that_fits_a_model_takes_a_vocabulary(tmp_path, command, capsys):
    import argparse
    import importlib

    from demo.cli.main import COMMANDS

    parser = argparse.ArgumentParser(prog=f"mrfetch {command}")
    importlib.import_module(COMMANDS[command][0]).add_arguments(parser)
    base = {"evaluate": [], "demo": [], "render": ["d", "--participant", "p", "--request", "0"],
            "patterns": ["d"], "view": ["d"]}[command]
    good = _write(tmp_path, "colour: red cherry\n")
    assert parser.parse_args(base + ["--vocabulary", str(good)]).vocabulary.lookup({"colour": ["red"]})["cherry"] \
        == ("red", "colour")
    assert parser.parse_args(base).vocabulary is DEFAULT_VOCABULARY
    bad = tmp_path / "bad.txt"
    bad.write_text("colour: red\nshape: Barrel\n", encoding="utf-8")
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(base + ["--vocabulary", str(bad)])
    assert exc.value.code == 2 and f"{bad}:2: 'Barrel'" in capsys.readouterr().err


def test_simulated_out_of_table_synonyms_are_unknown_to_the_robot_until_a_file_adds_them(tmp_path):
    from demo.participants.simulate import simulate
    from demo.participants.simulation_config import UNKNOWN_SYNONYMS, SimulationConfig, SpeechConfig
    from fusion.filter.prepare import prepare_participant
    from robot_assets import catalog

    table = {w for _, ws in DEFAULT_VOCABULARY.groups for w in ws} | set(DEFAULT_VOCABULARY.deictic)
    unknown = {w for _, ws in UNKNOWN_SYNONYMS for w in ws}
    assert not unknown & table, "an 'out-of-table' synonym is in the default table"
    cfg = SimulationConfig(participants=1, requests=4, speech=SpeechConfig(p_unknown_synonym=1.0))
    ds, truth = simulate(cfg, seed=0)
    person = next(iter(truth["participants"].values()))
    said = {w[0] for req in person["requests"] for w in req["words"] if w[3] == "attribute"}
    # every attribute is said with an out-of-table word (a spatial phrase may still name a neighbour's colour)
    assert said & unknown and said - unknown <= set(catalog.COLOURS)
    pid = ds.participants[0]
    heard = prepare_participant(ds, pid).final_tokens
    assert all(kind == "colour" for tokens in heard for kind, _ in tokens)  # no shape or size is understood
    lines = "\n".join(f"{kind}: {value} {' '.join(words)}" for value, words in UNKNOWN_SYNONYMS
                       for kind in [next(k for k, ws in DEFAULT_VOCABULARY.groups if value in ws)])
    voc = Vocabulary.from_file(_write(tmp_path, lines))
    with_file = prepare_participant(ds, pid, vocabulary=voc).final_tokens
    count = lambda toks: sum(sum(t.values()) for t in toks)  # noqa: E731
    assert count(with_file) > count(heard) and any(kind != "colour" for t in with_file for kind, _ in t)


@pytest.mark.parametrize("jobs", [1, 2])
def test_the_evaluation_prepares_with_the_vocabulary_it_is_given(tmp_path, jobs):
    """fusion.evaluation.folds.prepare (serially and in joblib workers, as
    ``mrfetch evaluate --jobs N --vocabulary FILE``) classifies with the vocabulary
    passed, not the default table."""
    from demo.participants.simulate import simulate
    from demo.participants.simulation_config import UNKNOWN_SYNONYMS, SimulationConfig, SpeechConfig
    from fusion.evaluation.folds import prepare
    from fusion.filter.prepare import prepare_participant

    cfg = SimulationConfig(participants=2, requests=3, speech=SpeechConfig(p_unknown_synonym=1.0))
    ds, _ = simulate(cfg, seed=0)
    lines = "\n".join(f"{kind}: {value} {' '.join(words)}" for value, words in UNKNOWN_SYNONYMS
                       for kind in [next(k for k, ws in DEFAULT_VOCABULARY.groups if value in ws)])
    voc = Vocabulary.from_file(_write(tmp_path, lines))
    got = prepare(ds, jobs=jobs, vocabulary=voc)
    for part in got.parts:
        want = prepare_participant(ds, part.participant_id, vocabulary=voc).final_tokens
        default = prepare_participant(ds, part.participant_id).final_tokens
        assert want != default, "the file must change what is understood for this test to mean anything"
        assert part.final_tokens == want


def test_without_unknown_synonyms_the_simulator_draws_what_it_drew_before():
    """p_unknown_synonym = 0 draws no random number for it: the data equal those of a
    simulator that has no out-of-table synonyms at all."""
    from demo.participants.simulate import simulate
    from demo.participants.simulation_config import SimulationConfig, SpeechConfig

    base = SimulationConfig(participants=2, requests=3)
    a, _ = simulate(base, seed=4)
    b, _ = simulate(base.with_(speech=SpeechConfig(unknown_synonyms=())), seed=4)
    assert list(a.datapoints["speech_text"]) == list(b.datapoints["speech_text"])
    np.testing.assert_array_equal(a.datapoints["t"], b.datapoints["t"])
