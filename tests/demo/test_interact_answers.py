"""The person's answer decides (demo/loop/answer.py): the vocabulary's answer phrases,
the explicit answer(), silence and unclear words (noted, the robot waits), and the
minimal participant of docs/interactive.md, run as written there, with the friction
an outside person meets (rows without the recording's columns, blocks outside the
catalogue, one calibration warning)."""
from __future__ import annotations

import importlib.util
import json
import math
import re
import warnings
from pathlib import Path

import pytest

from demo.cli.main import main
from demo.loop.answer import AnswerListener, explicit_answer
from demo.loop.commit_policy import ThresholdPolicy
from demo.loop.interactive import InteractConfig, ParticipantError, run_request
from demo.loop.interactive_robot import Robot
from demo.loop.robot_cost import ScenePicks
from demo.loop.interactive_session import run_person
from demo.loop.fitting import fit_interactive
from demo.loop.fitting import live_filter
from demo.participants.simulate import simulate_to
from demo.participants.simulation_config import SimulationConfig
from fusion.data.reader import read_dataset
from fusion.filter.calibration import Calibration, CalibrationFallbackWarning
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary, VocabularyError
from tests.demo.scripted_people import ScriptedPerson

# The small study has too few events of some patterns to fit their priors, which it says.
pytestmark = pytest.mark.filterwarnings("ignore::fusion.temporal.tp_model.TemporalPriorWarning")
DOC = Path(__file__).resolve().parents[2] / "docs" / "interactive.md"
PLANNING = 0.05


def _rows(listen, rows):
    return [listen.observe(t, {"speaking": s, "speech_text": x}) for t, s, x in rows]


def test_the_answer_is_read_after_a_speech_onset_not_from_a_late_word_of_the_request():
    """A word of the request recognised after the preview starts is no answer; the
    first answer phrase after the next speech onset is, at the row it appears."""
    listen = AnswerListener(10.0, "give me", speaking=False, end=12.0)  # committed at 9.8, shown from 10
    rows = [(9.9, 1, "give me"), (10.1, 1, "give me the red"), (10.8, 0, "give me the red"),
            (11.0, 1, "give me the red"), (11.3, 1, "give me the red um"), (11.6, 1, "give me the red um no"),
            (11.9, 1, "give me the red um no not")]
    heard = _rows(listen, rows)
    assert heard == [None, None, None, None, None, "no", None]  # "um" is no answer: it listens on
    assert (listen.answer, listen.answer_t, listen.source, listen.words) == ("no", 11.6, "speech", "um no")


@pytest.mark.parametrize("words, answer", [
    ("yes", "yes"), ("yeah and", "yes"), ("and perfect", "yes"), ("thank you", "yes"),
    ("no the other one", "no"), ("know the other one", "no"), ("know wrong one", "no"), ("nope", "no"),
    ("not that one", "no"), ("know", None), ("never mind", None), ("the red cube", None), ("that one", None),
])
def test_the_default_answer_phrases(words, answer):
    assert DEFAULT_VOCABULARY.answer_in(words) == answer


def test_answer_phrases_from_a_vocabulary_file(tmp_path):
    f = tmp_path / "v.txt"
    f.write_text("confirm: that one, sure\nreject: nah\n")
    v = Vocabulary.from_file(f)
    assert (v.answer_in("that one"), v.answer_in("nah"), v.answer_in("not that one")) == ("yes", "no", "no")
    assert v.fingerprint() == DEFAULT_VOCABULARY.fingerprint()  # answers play no part in the filter's fits
    f.write_text("confirm: sure\nreject: sure\n")
    with pytest.raises(VocabularyError, match=r"v.txt:2: 'sure' is already a confirm phrase"):
        Vocabulary.from_file(f)
    f.write_text("reject: No\n")
    with pytest.raises(VocabularyError, match=r"v.txt:1: 'No': an answer phrase is one or more lowercase words"):
        Vocabulary.from_file(f)


def test_silence_is_no_answer_the_robot_notes_it_waits_and_takes_a_late_answer():
    listen = AnswerListener(10.0, "the red one", speaking=False, end=13.0, grace_s=2.0)
    rows = [(11.0, 0, "the red one"), (14.9, 0, "the red one"), (15.1, 0, "the red one"),
            (16.0, 0, "the red one"), (16.5, 1, "the red one"), (17.0, 1, "the red one yes")]
    waiting = []
    for t, s, x in rows:
        listen.observe(t, {"speaking": s, "speech_text": x})
        waiting.append(listen.waiting)
    assert listen.no_answer_t == 15.1  # the first row past the end + grace
    assert (listen.answer, listen.answer_t) == ("yes", 17.0)  # a late answer is still taken
    assert waiting == [True] * 5 + [False]


def test_after_no_answer_the_robot_decides_again_once_the_person_says_more():
    listen = AnswerListener(10.0, "", speaking=False, end=11.0, grace_s=1.0)
    for t, s, x in [(10.5, 1, ""), (10.9, 1, "um"), (12.5, 0, "um"), (13.0, 1, "um the"), (13.2, 1, "um the red")]:
        listen.observe(t, {"speaking": s, "speech_text": x})
    assert listen.answer is None and listen.no_answer_t == 12.5 and not listen.waiting


class _Explicit:
    participant_id = "s01"

    def __init__(self, value):
        self.value = value

    def answer(self):
        return self.value


def test_the_explicit_answer_comes_first_and_is_checked():
    listen = AnswerListener(10.0, "", speaking=False, end=12.0)
    assert listen.observe(10.2, {"speaking": 0, "speech_text": ""}, explicit_answer(_Explicit("no"))) == "no"
    assert listen.source == "answer()"
    assert explicit_answer(object()) is None  # no answer() method: the speech decides
    with pytest.raises(ParticipantError, match=r"participant s01, request 3, t=1.5: answer\(\) returned 'maybe'"):
        explicit_answer(_Explicit("maybe"), 3, 1.5)


# ----------------------------------------------------------------------------- in the loop

@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return simulate_to(tmp_path_factory.mktemp("ds"), SimulationConfig(participants=4, requests=6), seed=2)


@pytest.fixture(scope="module")
def fitted(folder):
    return fit_interactive(read_dataset(folder), ("bf", "bf+tp"), cache=False)


@pytest.fixture(scope="module")
def table(folder):
    tab = read_dataset(folder).objects_of("p01")
    return [dict(tab.row(i)) for i in range(len(tab))]


class _Words(ScriptedPerson):
    """A scripted person who rejects with ``no`` and confirms with ``yes`` (words given)."""

    def __init__(self, objects, no="no", yes="yes", explicit=False, **kw):
        super().__init__(objects, **kw)
        self.no, self.yes, self.explicit = no, yes, explicit

    def show(self, object_id, start, end):
        super().show(object_id, start, end)
        at, word = self.answers[-1]
        self.answers[-1] = (at, "" if self.explicit else (self.yes if word == "yes" else self.no))

    def answer(self):
        if not self.explicit or not self.shows:
            return None
        return "yes" if self.shows[-1][0] == self.target else "no"


def _run(person, fitted, table, target, vocabulary=None):
    person.objects_checked = [dict(o, participant_id=person.participant_id) for o in person.objects]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationFallbackWarning)
        cal = Calibration().fit(None, person.participant_id)
    filt = live_filter(person.objects_checked, fitted["bf"], cal, "bf", vocabulary=vocabulary or DEFAULT_VOCABULARY)
    with ScenePicks(person.objects_checked, seed=0, planning_time_s=PLANNING, cache=False) as picks:
        return run_request(person, filt, Robot(picks), ThresholdPolicy(0.85), request_id=0, target_id=target,
                           config=InteractConfig(planning_time_s=PLANNING), vocabulary=vocabulary)


def test_a_word_the_robot_does_not_know_is_no_answer_until_the_vocabulary_has_it(fitted, table, tmp_path):
    """"nah" to the wrong first guess: the robot notes that no answer came and does not
    exclude the block; with ``reject: nah`` in the vocabulary it hears the no."""
    target = table[3]["object_id"]
    deaf = _run(_Words(table, no="nah"), fitted, table, target)
    first = deaf.previews[0]
    assert first.heard == "" and not math.isnan(first.no_answer_t) and first.no_answer_t > first.end
    f = tmp_path / "v.txt"
    f.write_text("reject: nah\n")
    heard = _run(_Words(table, no="nah"), fitted, table, target, Vocabulary.from_file(f))
    assert heard.previews[0].heard == "no" and heard.previews[0].heard_from == "speech"
    assert heard.outcome == "handed_over" and heard.handed_over_id == target


def test_a_participant_who_answers_explicitly_needs_no_words(fitted, table):
    target = table[3]["object_id"]
    out = _run(_Words(table, explicit=True), fitted, table, target)
    assert [p.heard_from for p in out.previews] == ["answer()"] * len(out.previews)
    assert out.previews[0].heard == "no" and out.previews[-1].heard == "yes"
    assert out.outcome == "handed_over" and out.handed_over_id == target


def test_a_request_that_ends_without_a_yes_hands_nothing_over(fitted, table):
    """The person ends the request during a right preview before answering: without
    a yes the robot hands nothing over (the old loop took the target's preview as taken)."""
    target = table[0]["object_id"]
    person = _Words(table)
    person.show = lambda oid, start, end: (ScriptedPerson.show(person, oid, start, end),
                                           setattr(person, "end", start + 0.3), person.answers.clear())
    out = _run(person, fitted, table, target)
    assert out.previews and out.previews[-1].correct and out.previews[-1].heard == ""
    assert out.outcome == "gave_up" and out.handed_over_id is None


# ----------------------------------------------------------------------------- the minimal participant

def _minimal_source() -> str:
    text = DOC.read_text(encoding="utf-8")
    m = re.search(r"<!-- minimal-participant -->\n```python\n(.*?)\n```", text, re.S)
    assert m, "docs/interactive.md has no minimal participant"
    return m.group(1)


@pytest.fixture(scope="module")
def minimal(tmp_path_factory):
    d = tmp_path_factory.mktemp("person")
    (d / "my_person.py").write_text(_minimal_source() + "\n\n\n" + CATALOGUE_FAULT)
    spec = importlib.util.spec_from_file_location("my_person", d / "my_person.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return d, module


CATALOGUE_FAULT = '''def make_pyramid(index, seed):
    person = MinimalPerson(index, seed)
    person.objects[1] = dict(person.objects[1], shape="pyramid")
    return person
'''


def test_the_minimal_participant_is_at_most_40_lines_and_gets_its_blocks(minimal, fitted):
    assert len(_minimal_source().splitlines()) <= 40
    _, module = minimal
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run = run_person(module.make_participant, 0, 0, fitted, 4,
                         {"bf": ThresholdPolicy(), "bf+tp": ThresholdPolicy()},
                         config=InteractConfig(planning_time_s=PLANNING), cache=False)
    out = run.results["bf"]
    assert [o.outcome for o in out] == ["handed_over"] * 4
    assert [o.handed_over_id for o in out] == [o.target_id for o in out]
    fallback = [w for w in caught if issubclass(w.category, CalibrationFallbackWarning)]
    assert len(fallback) == 1 and "participant 'm01'" in str(fallback[0].message)  # once a person


@pytest.mark.filterwarnings("ignore::fusion.filter.calibration.CalibrationFallbackWarning")  # no calibration
def test_the_minimal_participant_through_the_command_line(minimal, folder, tmp_path, capsys, monkeypatch):
    d, _ = minimal
    monkeypatch.syspath_prepend(str(d))
    out = tmp_path / "i.json"
    assert main(["interact", str(folder), "--participants", "1", "--requests", "2", "--models", "bf", "--quiet",
                 "--planning-time", "0.05", "--person-model", "my_person:make_participant", "--json", str(out),
                 "--no-cache"]) == 0
    doc = json.loads(out.read_text())
    assert [r["outcome"] for r in doc["models"]["bf"]["per_request"]] == ["handed_over"] * 2
    assert doc["training"] == {"m01": read_dataset(folder).participants}  # not in the data: all of them
    capsys.readouterr()
    code = main(["interact", str(folder), "--participants", "1", "--requests", "1", "--models", "bf", "--quiet",
                 "--planning-time", "0.05", "--person-model", "my_person:make_pyramid", "--no-cache"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "participant m01 objects:3: block o02: shape: 'pyramid' is not in the robot's block catalogue " \
           "(brick, cube, cylinder)" in err
