"""interact --renders' session records (demo/loop/session_record.py) read back by the
view (demo/view/sources.py): a scripted person's requests through the live loop
(demo.loop.interactive_session.run_person with ``record_for``), then each request's
timeline from the recorded folder.  The references are independent of the recorder:
the outcomes run_person returns (rows fused, previews, what was heard) and the
filter run again over the recorded rows with the exclusions at the rows where the
person's "no" was heard."""
from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from demo.loop.commit_policy import ThresholdPolicy
from demo.loop.interactive import InteractConfig
from demo.loop.fitting import fit_interactive
from demo.loop.interactive_session import run_person
from demo.loop.fitting import live_filter
from demo.loop.session_record import RECORDED_BELIEFS, SessionRecorderFactory
from demo.participants.simulate import simulate_to
from demo.participants.simulation_config import SimulationConfig
from demo.view.sources import SourceError, demo_timeline, interact_session, interact_sessions, replay_beliefs
from fusion.data.reader import read_dataset
from fusion.filter.calibration import Calibration, CalibrationFallbackWarning
from tests.demo.scripted_people import ScriptedPerson

pytestmark = pytest.mark.filterwarnings("ignore::fusion.filter.calibration.CalibrationFallbackWarning")
PLANNING = 0.05


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    folder = simulate_to(tmp_path_factory.mktemp("ds"), SimulationConfig(participants=3, requests=4), seed=3)
    ds = read_dataset(folder)
    fitted = fit_interactive(ds, ("bf",), cache=False)
    tab = ds.objects_of("p01")
    table = [dict(tab.row(i)) for i in range(len(tab))]
    out = tmp_path_factory.mktemp("renders")

    def factory(index, seed):
        person = ScriptedPerson(table, "s01")
        person.targets = lambda n: [table[3]["object_id"], table[0]["object_id"]][:n]
        return person

    run = run_person(factory, 0, 0, {"bf": fitted["bf"]}, 2, {"bf": ThresholdPolicy(0.85)},
                     config=InteractConfig(planning_time_s=PLANNING), cache=False,
                     record_for=SessionRecorderFactory(out, 0.85))
    return out, run, table, fitted["bf"]


def test_the_recorded_session_is_found_and_a_bad_choice_names_what_is_there(recorded):
    out, run, _, _ = recorded
    assert list(interact_sessions(out)) == [("bf", "s01")]
    assert interact_session(out, None, None) == out / "bf" / "s01" == interact_session(out / "bf", "bf", "s01")
    with pytest.raises(SourceError, match=r"no participant 'zz' under bf; participants: s01"):
        interact_session(out, "bf", "zz")
    with pytest.raises(SourceError, match=r"no session of model 'bf\+tp'; recorded: bf"):
        interact_session(out, "bf+tp", None)


def test_each_request_replays_as_the_person_and_the_robot_had_it(recorded):
    out, run, table, fitted = recorded
    outcomes = run.results["bf"]
    assert [o.outcome for o in outcomes] == ["handed_over", "handed_over"]
    assert sum(len(o.previews) for o in outcomes) >= 3  # at least one wrong guess: a "no" and its exclusion
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationFallbackWarning)
        filt = live_filter([dict(o, participant_id="s01") for o in table], fitted, Calibration().fit(None, "s01"),
                           "bf")
    for o in outcomes:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # the recorded beliefs at the commits are the previews'
            tl = demo_timeline(out / "bf" / "s01", o.request_id)
        assert (len(tl.rows), tl.t[-1], tl.target_id) == (o.n_rows, o.end_t, o.target_id)
        assert [(g.object_id, g.t, g.correct) for g in tl.guesses] == [
            (p.object_id, p.t, {"yes": True, "no": False}[p.heard]) for p in o.previews]
        assert [g.answer_t for g in tl.guesses] == [p.answer_t for p in o.previews]
        assert tl.exclusions == [(p.answer_t, p.object_id) for p in o.previews if p.heard == "no"]
        assert [g.motion_start_t for g in tl.guesses] == pytest.approx([p.start for p in o.previews])
        # the filter again over the recorded rows, each "no" excluded after the row it was heard at
        no_at = {}
        for p in o.previews:
            if p.heard == "no":
                no_at.setdefault(tl.row_index(p.answer_t), []).append(p.object_id)
        again = replay_beliefs(filt, tl.rows, no_at, o.target_id)
        np.testing.assert_allclose(np.array(tl.beliefs), np.array(again), atol=1e-12)
        for p in o.previews:  # the belief at each commit is the preview's
            assert tl.beliefs[p.row][tl.object_ids.index(p.object_id)] == pytest.approx(p.belief, abs=1e-12)


def test_a_damaged_record_is_refused_naming_the_file(recorded, tmp_path):
    out, run, _, _ = recorded
    import shutil

    copy = tmp_path / "s01"
    shutil.copytree(out / "bf" / "s01", copy)
    np.savez(copy / RECORDED_BELIEFS, object_ids=np.array(["o01"]), r0=np.zeros((2, 1)))
    with pytest.raises(SourceError, match=r"beliefs.npz: object_ids \['o01'\] are not the scene's"):
        demo_timeline(copy, 0)
    doc = json.loads((copy / "summary.json").read_text())
    doc["session"]["recorded"]["dataset"] = "../elsewhere"
    (copy / "summary.json").write_text(json.dumps(doc))
    with pytest.raises(SourceError, match=r"recorded.dataset' must name a file inside the folder"):
        demo_timeline(copy, 0)
    assert not math.isnan(run.wall_s)
