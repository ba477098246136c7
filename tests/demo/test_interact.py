"""The live loop (demo/loop/interactive.py): scripted people give the outcomes
their script implies, rows are checked with clear errors, decisions never read
the target columns, and replayed people get the replayed evaluation's first
decisions."""
from __future__ import annotations

import math

import numpy as np
import pytest

from demo.loop.commit_policy import FORCED_AFTER_S, SilenceClock, ThresholdPolicy
from demo.loop.interactive import InteractConfig, ParticipantError, run_request
from demo.loop.interactive_robot import Robot
from demo.loop.robot_cost import ScenePicks
from demo.loop.interactive_session import make_person, run_person
from demo.loop.fitting import fit_interactive
from demo.loop.fitting import live_filter
from demo.participants.replay import ReplayParticipant
from demo.participants.simulate import simulate
from demo.participants.simulation_config import SimulationConfig
from fusion.config import MODELS, FilterConfig
from fusion.evaluation.folds import fold_batches, prepare
from fusion.filter.calibration import Calibration
from fusion.filter.replay import replay
from tests.demo.scripted_people import ANSWER_AFTER, DT, SPEECH_TO, ScriptedPerson

pytestmark = pytest.mark.filterwarnings("ignore::fusion.filter.calibration.CalibrationFallbackWarning")
PLANNING = 0.05  # a fixed planning time: the timeline does not depend on the machine


@pytest.fixture(scope="module")
def small():
    ds, _ = simulate(SimulationConfig(participants=6, requests=8), seed=1)
    return ds


@pytest.fixture(scope="module")
def fitted(small):
    return fit_interactive(small, MODELS, cache=False)


@pytest.fixture(scope="module")
def table(small):
    tab = small.objects_of(small.participants[0])
    return [tab.row(i) for i in range(len(tab))]


@pytest.fixture(scope="module")
def picks(table, tmp_path_factory):
    with ScenePicks(table, seed=0, planning_time_s=PLANNING, cache=False) as p:
        yield p


def _run(person, fitted, picks, model, target, policy=None, **config):
    filt = live_filter(person.objects_checked, fitted[model], Calibration().fit(None, person.participant_id), model)
    return run_request(person, filt, Robot(picks), policy or ThresholdPolicy(0.85), request_id=0,
                       target_id=target, config=InteractConfig(planning_time_s=PLANNING, **config))


def _person(table, **kw) -> ScriptedPerson:
    p = ScriptedPerson(table, **kw)
    p.objects_checked = [dict(o, participant_id=p.participant_id) for o in p.objects]
    return p


@pytest.mark.parametrize("model", MODELS)
def test_scripted_person_gets_the_outcomes_its_script_implies(table, fitted, picks, model):
    """Nothing informative before a preview: the forced decision comes FORCED_AFTER_S
    after the last word and takes the first block (uniform belief); it is wrong, the
    person says no and points at the target, and the next commit is voluntary, right,
    and handed over."""
    target = table[3]["object_id"]
    person = _person(table)
    out = _run(person, fitted, picks, model, target)
    assert [p.object_id for p in out.previews] == [table[0]["object_id"], target]
    first, second = out.previews
    assert not first.voluntary and not first.correct
    assert first.t == pytest.approx(SPEECH_TO + FORCED_AFTER_S)  # silence since the last word (t=1.5)
    assert first.start == pytest.approx(first.t + PLANNING)
    assert first.end == pytest.approx(first.start + picks.cost(first.object_id).duration_s)
    # the answer is heard at the first row at or after the "no"
    assert first.answer_t == pytest.approx(math.ceil((first.end + ANSWER_AFTER) / DT) * DT)
    assert second.voluntary and second.correct and second.belief >= 0.85
    assert first.answer_t <= second.t < first.answer_t + FORCED_AFTER_S  # pointing decides before silence would
    assert out.outcome == "handed_over"
    assert person.shows == [(p.object_id, p.start, p.end) for p in out.previews]
    ex = picks.execution_s(target)
    assert out.execution_s == pytest.approx(ex)
    assert out.handover_end_t == pytest.approx(max(out.end_t, second.end) + ex)
    assert out.time_to_handover_s == pytest.approx(out.handover_end_t - 0.5)  # speech onset at 0.5 s
    assert out.n_wrong == 1 and out.motion()["wrong_motion_s"] == pytest.approx(first.robot_time_s)
    assert out.previews[0].said == "no" and out.previews[1].said == "yes"


def test_scripted_person_first_block_is_right_at_once(table, fitted, picks):
    target = table[0]["object_id"]
    out = _run(_person(table), fitted, picks, "bf", target)
    assert [(p.object_id, p.voluntary, p.correct) for p in out.previews] == [(target, False, True)]
    assert out.outcome == "handed_over"


def test_scripted_person_who_gives_up_after_two_wrong_previews(table, fitted, picks):
    """Never points: every guess is forced, blocks in table order (each wrong one
    excluded when its answer is heard), and the person gives up at the second."""
    target = table[5]["object_id"]
    out = _run(_person(table, give_up_after=2, point=False), fitted, picks, "bf+tp+oa", target)
    assert [p.object_id for p in out.previews] == [table[0]["object_id"], table[1]["object_id"]]
    assert not any(p.voluntary or p.correct for p in out.previews)
    assert out.outcome == "gave_up"
    assert math.isnan(out.time_to_handover_s)
    # the second forced decision: FORCED_AFTER_S after the first answer ("no", a sound)
    assert out.previews[1].t == pytest.approx(out.previews[0].answer_t + FORCED_AFTER_S, abs=DT)
    assert out.previews[1].said == "never mind"


def test_no_forced_decision_without_it(table, fitted, picks):
    out = _run(_person(table, give_up_after=1), fitted, picks, "bf", table[2]["object_id"], forced_after_s=None)
    assert out.previews == [] and out.outcome == "gave_up"


@pytest.mark.parametrize("model", MODELS)
def test_decisions_never_read_the_target_columns(table, fitted, picks, model):
    """The rows' target_id and wizard_guess_id hold a decoy block: nothing changes."""
    target = table[3]["object_id"]
    honest = _run(_person(table), fitted, picks, model, target)
    decoy = _run(_person(table, decoy=table[7]["object_id"]), fitted, picks, model, target)
    key = lambda o: [(p.object_id, p.t, p.voluntary, p.belief) for p in o.previews]
    assert key(decoy) == key(honest)


@pytest.mark.parametrize("column, value, message", [
    ("head_x", "abc", "column head_x: expected a number, found 'abc'"),
    ("speaking", 2, "column speaking: expected a boolean 0 or 1, found 2"),
    ("request_id", 7, "column request_id: 7 is not this request (0)"),
    ("t", 0.5, "column t: t decreases within the request: 0.5 after 1.0"),
    ("t", float("inf"), "column t: must be a finite number, found inf"),
    ("speech_text", 3.0, "column speech_text: expected text, found 3.0"),
    ("target_id", "nope", "column target_id: 'nope' is not an object of participant 's01''s scene"),
])
def test_bad_rows_give_a_clear_error(table, fitted, picks, column, value, message):
    person = _person(table, columns={1.25: {column: value}})
    with pytest.raises(ParticipantError) as err:
        _run(person, fitted, picks, "bf", table[3]["object_id"])
    text = str(err.value)
    assert text.startswith("participant s01, request 0, t=")
    assert message in text
    assert "numpy" not in text


def test_a_row_without_a_column_is_an_error(table, fitted, picks):
    class Missing(ScriptedPerson):
        def next_row(self):
            row = super().next_row()
            if row is not None and row["t"] == 1.0:
                del row["head_yaw"]
            return row

    person = Missing(table)
    person.objects_checked = [dict(o, participant_id="s01") for o in person.objects]
    with pytest.raises(ParticipantError, match=r"participant s01, request 0, t=1.0: column head_yaw: required "
                                               r"column missing"):
        _run(person, fitted, picks, "bf", table[3]["object_id"])


@pytest.mark.parametrize("error", [TypeError("show() got an unexpected keyword"), KeyError("o99")])
def test_a_fault_in_a_participants_show_stops_the_run_naming_it(table, fitted, picks, error):
    # A bug in someone's participant must not pass for a refused preview.
    class Faulty(ScriptedPerson):
        def show(self, object_id, start, end):
            raise error

    person = Faulty(table)
    person.objects_checked = [dict(o, participant_id="s01") for o in person.objects]
    with pytest.raises(ParticipantError, match=r"participant s01, request 0, t=[0-9.]+: show\('o\d+', .*\) raised "
                                               + type(error).__name__) as err:
        _run(person, fitted, picks, "bf", table[3]["object_id"])
    assert err.value.__cause__ is error


def test_a_preview_refused_with_valueerror_ends_the_decisions(table, fitted, picks):
    class Refusing(ScriptedPerson):
        def show(self, object_id, start, end):
            raise ValueError("the request is over")

    person = Refusing(table)
    person.objects_checked = [dict(o, participant_id="s01") for o in person.objects]
    out = _run(person, fitted, picks, "bf", table[3]["object_id"])
    assert out.previews == [] and out.outcome == "gave_up"


def test_a_bad_table_is_an_error(table, fitted):
    bad = [dict(o) for o in table]
    bad[2]["colour"] = "Red"
    bad[4]["x"] = "left"

    def factory(index, seed):
        p = ScriptedPerson(bad)
        return p

    with pytest.raises(ParticipantError) as err:
        run_person(factory, 0, 0, {"bf": fitted["bf"]}, 1, {"bf": ThresholdPolicy()}, cache=False)
    assert "participant s01 objects:3: colour: expected a lowercase word, found 'Red'" in str(err.value)
    assert "participant s01 objects:5: x: expected a number, found 'left'" in str(err.value)


def test_a_factory_that_makes_no_participant_is_an_error():
    with pytest.raises(ParticipantError, match=r"returned a dict, not a Participant \(missing: participant_id, "
                                               r"objects, calibration, start, next_row, show"):
        make_person(lambda i, s: {}, 0, 0, "m:f")
    with pytest.raises(ParticipantError, match=r"m:f\(0, 0\) failed: ZeroDivisionError"):
        make_person(lambda i, s: 1 / 0, 0, 0, "m:f")


def test_silence_clock():
    clock = SilenceClock(2.0)
    rows = [(0.0, 0, ""), (1.0, 0, ""), (2.0, 1, ""), (2.5, 1, "a"), (3.0, 0, "a"), (4.4, 0, "a"), (4.5, 0, "a")]
    due = []
    for t, s, text in rows:
        clock.observe(t, {"speaking": s, "speech_text": text})
        due.append(clock.due(t))
    assert due == [False, False, False, False, False, False, True]  # due 2 s after the last sound (t=2.5)


# ----------------------------------------------------------------------------- replay agreement

# BF+TP+OA*'s inner leave-one-participant-out fits four of the small study's people:
# too few deictic events to fit that prior, which it says (and scores without it).
REPLAY_MODELS = [pytest.param(m, marks=pytest.mark.filterwarnings("ignore::fusion.temporal.tp_model.TemporalPriorWarning"))
                 if m == "bf+tp+oa*" else m for m in MODELS]


@pytest.mark.parametrize("model", REPLAY_MODELS)
def test_replayed_people_get_the_replays_first_decisions(small, model):
    """A participant who replays their recording and ignores show: with the models
    fitted on the other participants (as the evaluation's fold), no forced
    decision and decisions from the first row (as the replay), the live loop's first commit is the batched replay's first voluntary
    decision (same row, block and belief); where the replay only forces one at the
    last row, the live loop never commits."""
    held = small.participants[1]
    others = small.subset([p for p in small.participants if p != held])
    fitted = fit_interactive(others, (model,), cache=False)
    config = FilterConfig()
    prep = prepare(small, config)
    batch = fold_batches(prep, prep.participants.index(held), (model,), config)[model]
    res = replay(batch, config.threshold)
    person = ReplayParticipant(small, held)
    run = run_person(lambda i, s: ReplayParticipant(small, held), 0, 0, fitted, 4, {model: ThresholdPolicy()},
                     config=InteractConfig(forced_after_s=None, after_onset=False, planning_time_s=PLANNING),
                     cache=False)
    assert run.participant_id == held
    outs = run.results[model]
    assert [o.target_id for o in outs] == person.targets(4)
    a = res.attempts
    checked = 0
    for r, out in enumerate(outs):
        if model in ("bf+tp+oa", "bf+tp+oa*") and not all(o.handed_over_id == o.target_id for o in outs[:r]):
            break  # the evaluation's OA learns from every target, the live loop from the blocks it heard a yes to
        first = np.flatnonzero(a["request"] == r)[0]
        if a["voluntary"][first]:
            p = out.previews[0]
            assert p.voluntary
            assert p.object_id == batch.object_ids[r][a["slot"][first]]
            assert p.t == pytest.approx(a["t"][first])
            assert p.belief == pytest.approx(a["belief"][first], abs=1e-9)
            assert out.decision_time_first_s == pytest.approx(res.first_time[r])
            checked += 1
        else:
            assert out.previews == []
    assert checked >= 2  # the comparison is not empty
