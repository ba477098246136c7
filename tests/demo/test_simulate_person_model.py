"""``mrfetch simulate OUT --person-model MODULE:FUNCTION``: any participant recorded by
the protocol wizard (demo/participants/protocol_wizard.py).  The scripted people
below are written here, not taken from the simulator, so the rows, targets and
guesses a dataset must hold can be stated from their script."""
from __future__ import annotations

import math

import numpy as np
import pytest

from demo.cli.main import main
from demo.participants.behaviour import Scene
from demo.participants.protocol_wizard import ProtocolWizard, attribute_words, record_request, scene_words
from demo.participants.seeds import WIZARD_STREAM, child_seed, request_seed, study_targets
from demo.participants.simulate import read_truth, simulate_to
from demo.participants.simulation_config import SimulationConfig, WizardConfig
from fusion.data.reader import read_dataset
from fusion.data.schema import DATAPOINT_COLUMNS

DT = 0.5  # a row every 0.5 s
SAY_AT = 1.0  # the request's words come one per row from here
ANSWER_AFTER = 1.0  # "yes" / "no ..." this long after a preview starts
END_AFTER = 2.0  # a confirmed request ends this long after the right preview starts
GIVE_UP_AT = 4  # wrong previews
OBJECTS = [  # twins of two kinds, and two others
    dict(object_id="a", x=0.1, y=-0.2, z=0.02, colour="red", shape="cube", size="small"),
    dict(object_id="b", x=0.1, y=0.2, z=0.02, colour="red", shape="cube", size="small"),
    dict(object_id="c", x=-0.1, y=-0.2, z=0.03, colour="blue", shape="cylinder", size="large"),
    dict(object_id="d", x=-0.1, y=0.2, z=0.03, colour="blue", shape="cylinder", size="large"),
    dict(object_id="e", x=0.0, y=0.0, z=0.02, colour="green", shape="brick", size="small"),
]


class SayingPerson:
    """Says "the COLOUR SHAPE" of the target, one word a row from ``SAY_AT``
    (speaking while the words come); head and hands never tracked, unless ``point``:
    then the right hand's pointing flag is set while the request is said.  A right
    preview: "yes" ``ANSWER_AFTER`` after it starts, and the request ends
    ``END_AFTER`` after it starts.  A wrong one: "no" and "the COLOUR SHAPE" again,
    from ``ANSWER_AFTER`` after it starts; at the ``GIVE_UP_AT``-th wrong one "never
    mind" and the request ends.  The rows' target_id and wizard_guess_id hold the
    decoy "e", which a recorder must not keep.  ``bad``: (t, column, value) of a bad cell."""

    def __init__(self, index: int, *, words: str | None = None, point: bool = False, bad=None):
        self.participant_id = f"s{index + 1:02d}"
        self.objects = [dict(o) for o in OBJECTS]
        self.calibration: list[dict] = []
        self.words, self.point, self.bad = words, point, bad

    def start(self, request_id: int, target_id: str) -> None:
        self.request_id, self.target = request_id, target_id
        tgt = next(o for o in OBJECTS if o["object_id"] == target_id)
        said = self.words if self.words is not None else f"the {tgt['colour']} {tgt['shape']}"
        self.phrase = said.split()
        self.script = [(SAY_AT + DT * i, w) for i, w in enumerate(self.phrase)]  # (t, word)
        self.k, self.end, self.wrong = 0, math.inf, 0
        self.shows: list[tuple[str, float, float]] = []

    def show(self, object_id: str, start: float, end: float) -> None:
        assert start >= (self.k - 1) * DT - 1e-9, "a preview may not start before the last row returned"
        self.shows.append((object_id, start, end))
        self.script = [(t, w) for t, w in self.script if t <= start]  # cut what was not said yet
        at = start + ANSWER_AFTER
        if object_id == self.target:
            self.script.append((at, "yes"))
            self.end = start + END_AFTER
            return
        self.wrong += 1
        if self.wrong >= GIVE_UP_AT:
            self.script.append((at, "never mind"))
            self.end = at + DT
            return
        self.script += [(at + DT * i, w) for i, w in enumerate(["no"] + self.phrase)]

    def next_row(self):
        t = round(self.k * DT, 6)
        if t > self.end or t > 300.0:
            return None
        self.k += 1
        said = [w for at, w in self.script if at <= t]
        row = {name: (math.nan if kind == "float" else "") for name, kind, _ in DATAPOINT_COLUMNS}
        row.update(participant_id=self.participant_id, request_id=self.request_id, t=t,
                   speaking=int(any(at <= t < at + DT for at, _ in self.script)), speech_text=" ".join(said),
                   head_fixation="", left_pointing="", right_pointing=int(self.point and SAY_AT <= t <= 3.0),
                   target_id="e", wizard_guess_id="e")
        if self.bad and math.isclose(t, self.bad[0]):
            row[self.bad[1]] = self.bad[2]
        return row


def make_participant(index: int, seed: int) -> SayingPerson:
    return SayingPerson(index)


def make_bad_participant(index: int, seed: int) -> SayingPerson:
    return SayingPerson(index, bad=(1.5, "head_x", "abc"))


SPEC = "tests.demo.test_simulate_person_model:make_participant"


def _requests(ds):
    """[(pid, request_id, rows as dicts)] in file order."""
    out = []
    for k in range(len(ds.requests)):
        tab = ds.request_rows(k)
        rows = [tab.row(i) for i in range(len(tab))]
        out.append((rows[0]["participant_id"], rows[0]["request_id"], rows))
    return out


def test_a_scripted_person_gives_the_rows_targets_and_guesses_its_script_implies(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["simulate", str(out), "--participants", "2", "--requests", "4", "--seed", "3",
                 "--person-model", SPEC]) == 0
    assert main(["validate", str(out)]) == 0
    capsys.readouterr()
    assert not (out / "truth.json").exists()
    ds = read_dataset(out)
    assert ds.participants == ["s01", "s02"]
    assert ds.objects_of("s01")["object_id"].tolist() == [o["object_id"] for o in OBJECTS]
    reqs = _requests(ds)
    assert [(p, r) for p, r, _ in reqs] == [(p, r) for p in ("s01", "s02") for r in range(4)]
    ids = [o["object_id"] for o in OBJECTS]
    for index, pid in enumerate(("s01", "s02")):
        targets = [rows[0]["target_id"] for p, _, rows in reqs if p == pid]
        assert targets == study_targets(ids, 4, 3, index)  # the simulated study's rule on this table
        assert len(set(targets)) == 4  # one pass over five blocks: no block twice
    for pid, r, rows in reqs:
        target = rows[0]["target_id"]
        assert {row["target_id"] for row in rows} == {target}  # the decoy "e" is not kept
        ts = [row["t"] for row in rows]
        assert ts == [DT * i for i in range(len(rows))]  # the script's rows, all of them
        guesses = [row["wizard_guess_id"] for row in rows]
        changes = [(row["t"], g) for row, g, prev in zip(rows, guesses, [""] + guesses) if g != prev]
        shown = [g for _, g in changes]
        assert "" not in shown and len(shown) == len(set(shown))  # a wrong guess is not guessed again
        kind = next(o for o in OBJECTS if o["object_id"] == target)
        # the first guess comes after the deliberation drawn from the wizard's seed, at the first row after it
        rng = np.random.default_rng(child_seed(request_seed(3, int(pid[1:]) - 1, r), WIZARD_STREAM))
        deliberation = 15.0 * math.exp(rng.normal(0.0, 0.45))
        assert changes[0][0] == pytest.approx(math.ceil((SAY_AT + deliberation) / DT) * DT)
        for (t, g), (t_next, _) in zip(changes, changes[1:] + [(None, None)]):
            after = [row for row in rows if row["t"] >= t]
            assert after[0]["speech_text"].split()[-3:] == ["the", kind["colour"], kind["shape"]]  # said before it
            if g == target:  # confirmed: "yes", and the request ends END_AFTER after the preview starts
                assert t_next is None and rows[-1]["t"] == pytest.approx(t + END_AFTER)
                assert rows[-1]["speech_text"].endswith("yes")
            elif t_next is None:  # the GIVE_UP_AT-th wrong guess: "never mind"
                assert len(shown) == GIVE_UP_AT and rows[-1]["speech_text"].endswith("never mind")
            else:  # rejected, said again, and the next guess only after the new round's deliberation
                assert t_next - t > ANSWER_AFTER
        if shown[-1] != target:
            assert len(shown) == GIVE_UP_AT


def _wizard(cfg: WizardConfig, target: str, seed: int = 0) -> ProtocolWizard:
    return ProtocolWizard(np.random.default_rng(seed), Scene([dict(o) for o in OBJECTS]), target, cfg)


# p = p_base + p_per_attribute * attribute words + p_pointed * pointed + p_per_round * round
ONLY_ATTRIBUTES = WizardConfig(p_base=0.0, p_per_attribute=0.5, p_pointed=0.0, p_per_round=0.0, p_max=1.0,
                               deliberation_median=2.0, deliberation_sigma=0.0)


@pytest.mark.parametrize("words, right_first", [
    ("the red cube", True),  # two attribute words: p = 1
    ("the little square one", True),  # synonyms count (the project's vocabulary)
    ("that one please", False),  # none: p = 0
])
def test_the_guess_counts_the_attribute_words_of_the_recognised_speech(words, right_first):
    person = SayingPerson(0, words=words)
    wizard = _wizard(ONLY_ATTRIBUTES, "a")
    rows = record_request(person, wizard, 0, "a")
    first = person.shows[0][0]
    assert (first == "a") is right_first
    # the first guess at the first row at or after the first recognised word + the deliberation (2 s)
    assert person.shows[0][1] == pytest.approx(SAY_AT + 2.0)
    assert person.shows[0][2] - person.shows[0][1] == pytest.approx(WizardConfig().preview_s)
    assert rows[-1]["wizard_guess_id"] == person.shows[-1][0]
    assert attribute_words(words, scene_words(OBJECTS)) == (2 if right_first else 0)


def test_a_flagged_pointing_counts_as_pointed():
    cfg = WizardConfig(p_base=0.0, p_per_attribute=0.0, p_pointed=1.0, p_per_round=0.0, p_max=1.0,
                       deliberation_median=2.0, deliberation_sigma=0.0)
    pointing = SayingPerson(0, words="that one", point=True)
    record_request(pointing, _wizard(cfg, "c"), 0, "c")
    assert [s[0] for s in pointing.shows] == ["c"]
    still = SayingPerson(0, words="that one")
    record_request(still, _wizard(cfg, "c"), 0, "c")
    assert still.shows[0][0] != "c"


def test_the_simulators_people_as_person_model_give_a_valid_dataset_with_the_studys_targets(tmp_path, capsys):
    out, ref = tmp_path / "pm", tmp_path / "ref"
    assert main(["simulate", str(out), "--participants", "2", "--requests", "3", "--seed", "1",
                 "--person-model", "demo.participants.reactive:make_participant"]) == 0
    assert main(["validate", str(out)]) == 0
    capsys.readouterr()
    simulate_to(ref, SimulationConfig(participants=2, requests=3), seed=1)
    ds, want = read_dataset(out), read_dataset(ref)
    assert ds.objects.equals(want.objects) and ds.calibration.equals(want.calibration)  # the same people
    truth = read_truth(ref)["participants"]
    for pid, r, rows in _requests(ds):
        assert rows[0]["target_id"] == truth[pid]["requests"][r]["target_id"]  # the same targets
        assert rows[0]["speech_text"] == ""  # the person's own rows
    assert ds.meta["simulator"]["person_model"] == "demo.participants.reactive:make_participant"


@pytest.mark.parametrize("args, message", [
    (["--person-model", "no_such_module_x:make"], "cannot import 'no_such_module_x'"),
    (["--person-model", "demo.participants.replay:nope"], "demo.participants.replay has no function 'nope'"),
    (["--person-model", "justtext"], "--person-model must look like MODULE:FUNCTION, got 'justtext'"),
])
def test_a_person_model_that_cannot_be_loaded_exits_2(args, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["simulate", str(tmp_path / "x"), *args])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


@pytest.mark.parametrize("args, message", [
    (["--person-model", "tests.demo.scripted_people:not_a_person"],
     "tests.demo.scripted_people:not_a_person(0, 0) returned a object, not a Participant (missing: participant_id"),
    (["--person-model", SPEC, "--sampling", "60"], "--sampling configure the project's simulated people"),
])
def test_a_factory_that_makes_no_participant_exits_2(args, message, tmp_path, capsys):
    assert message in _refused(tmp_path, capsys, *args, requests=1)


def _refused(tmp_path, capsys, *args, requests: int = 2) -> str:
    """``mrfetch simulate`` of one person with ``args``: it must exit 2 with an error and
    no traceback, and leave no OUT (all or nothing); the error text."""
    out = tmp_path / "x"
    assert main(["simulate", str(out), "--participants", "1", "--requests", str(requests), *args]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and not out.exists()
    return err


def test_a_bad_row_names_participant_request_t_and_column(tmp_path, capsys):
    err = _refused(tmp_path, capsys, "--person-model", "tests.demo.test_simulate_person_model:make_bad_participant")
    assert "participant s01, request 0, t=1.5: column head_x: expected a number, found 'abc'" in err


class FaultyShowPerson(SayingPerson):
    def show(self, object_id: str, start: float, end: float) -> None:
        raise TypeError("a bug in the participant")


def make_faulty_participant(index: int, seed: int) -> FaultyShowPerson:
    return FaultyShowPerson(index)


def test_a_fault_in_show_stops_the_recording_naming_it(tmp_path, capsys):
    # show_preview (protocol_checks): only ValueError is a refused preview; a bug is not recorded around.
    err = _refused(tmp_path, capsys, "--person-model",
                   "tests.demo.test_simulate_person_model:make_faulty_participant")
    assert "participant s01, request 0, t=" in err and "raised TypeError: a bug in the participant" in err
