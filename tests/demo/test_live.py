"""``mrfetch live`` over LSL on loopback (demo/live/): a scripted person published by
the headset stand-in gets, through the live robot, the outcomes and commits that
``interact``'s loop gives the same person; the robot's events follow the spec; the
recording holds the person's rows; and the faults of issue 26 (a vanished stream, a
lost session stream, a malformed session sample, two people on one machine,
Ctrl-C) are handled as it says.  Short scripted people: a few seconds a request."""
from __future__ import annotations

import _thread
import contextlib
import traceback
import json
import math
import os
import threading
import urllib.request

import pytest

pytestmark = [pytest.mark.extras,
              pytest.mark.filterwarnings("ignore::fusion.filter.calibration.CalibrationFallbackWarning")]
pytest.importorskip("pylsl")

from demo.cli.main import main  # noqa: E402  (after the importorskip: these need pylsl)
from demo.live.headset import Headset  # noqa: E402
from demo.live.robot import PickWorker, RobotEvents  # noqa: E402
from demo.live.session import connect, run_session  # noqa: E402
from demo.loop.answer import EXPLICIT  # noqa: E402
from demo.loop.commit_policy import ThresholdPolicy  # noqa: E402
from demo.loop.interactive import InteractConfig, person_calibration, run_request  # noqa: E402
from demo.loop.interactive_robot import Robot  # noqa: E402
from demo.loop.robot_cost import ScenePicks  # noqa: E402
from demo.loop.fitting import fit_interactive  # noqa: E402
from demo.loop.fitting import live_filter  # noqa: E402
from demo.participants.protocol_checks import person_objects  # noqa: E402
from demo.view.live import SessionView  # noqa: E402  (viser: the live extra has it, for --view)
from demo.participants.simulate import simulate  # noqa: E402
from demo.participants.simulation_config import SimulationConfig  # noqa: E402
from fusion.data.live_streams import LEFT, SESSION  # noqa: E402
from fusion.data.reader import read_dataset  # noqa: E402
from tests.demo.scripted_people import ScriptedPerson  # noqa: E402

PLANNING = 0.05
CONFIG = InteractConfig(planning_time_s=PLANNING, forced_after_s=2.0)


def _pid(name: str) -> str:
    """A participant id no other test, and no other process on this machine (an xdist
    worker, another engineer's run), uses: LSL resolves streams machine-wide, by
    ``desc/participant``, so two sessions with one id would connect to each other's streams."""
    return f"{name}-{os.getpid()}"


@pytest.fixture(scope="module", autouse=True)
def loopback(tmp_path_factory):
    """LSL discovery on loopback only: an lsl_api.cfg naming 127.0.0.1 and nothing else."""
    cfg = tmp_path_factory.mktemp("lsl") / "lsl_api.cfg"
    cfg.write_text("[lab]\nKnownPeers = {127.0.0.1}\n")
    old = os.environ.get("LSLAPICFG")
    os.environ["LSLAPICFG"] = str(cfg)  # read by liblsl at its first use in this process
    yield
    if old is None:
        os.environ.pop("LSLAPICFG", None)
    else:
        os.environ["LSLAPICFG"] = old


@pytest.fixture(scope="module")
def small():
    ds, _ = simulate(SimulationConfig(participants=2, requests=4), seed=1)
    return ds


@pytest.fixture(scope="module")
def fitted(small):
    return fit_interactive(small, ["bf"], cache=False)["bf"]


def _table(small, k=0):
    tab = small.objects_of(small.participants[k])
    return [tab.row(i) for i in range(len(tab))]


class QuickPerson(ScriptedPerson):
    """Says "give me that one" and points at the target with the right hand from the
    start: the robot commits soon after the speech onset, the person says yes 0.5 s
    after the preview and ends the request 1 s after it.  ``fault(t)`` is called before
    each row is handed over (the tests' faults); ``left`` gives the left hand a pose."""

    def __init__(self, objects, pid, fault=None, left=False):
        super().__init__(objects, participant_id=pid)
        self.fault, self.left, self.log = fault, left, []

    def start(self, request_id, target_id):
        super().start(request_id, target_id)
        self.pointing_from = 0.0

    def next_time(self):
        t = round(self.k * 0.25, 6)
        return None if t > self.end else t

    def next_row(self):
        row = super().next_row()
        if row is None:
            return None
        if self.left:
            row.update(left_tip_x=-0.4, left_tip_y=0.2, left_tip_z=0.05, left_dir_x=0.0, left_dir_y=0.0,
                       left_dir_z=-1.0, left_pointing=0)
        if self.fault is not None:
            self.fault(self.request_id, row["t"])
        self.log.append(dict(row))
        return row


class ButtonPerson(QuickPerson):
    """QuickPerson who answers a preview with the session stream's ``feedback`` (a
    button) and never in speech."""

    def start(self, request_id, target_id):
        super().start(request_id, target_id)
        self.explicit = None

    def show(self, object_id, start, end):
        super().show(object_id, start, end)
        self.answers = [(at, word) for at, word in self.answers if word not in ("yes", "no")]  # silent
        self.explicit = "yes" if object_id == self.target else "no"

    def answer(self):
        return self.explicit


@contextlib.contextmanager
def _headsets(made: list):
    """Keeps each Headset made meanwhile in ``made`` (a fault takes one of its streams away)."""
    orig = Headset.__init__

    def init(self, *a, **kw):
        orig(self, *a, **kw)
        made.append(self)

    Headset.__init__ = init
    try:
        yield made
    finally:
        Headset.__init__ = orig


def _run(fitted, person, targets, *, record=None, robot_pid=None, extra_people=(), observers=()):
    """The headset stand-in publishing ``person`` (thread) and the live robot (here)."""
    headset = Headset(person, say=lambda s: None)
    seen = []

    def side():
        try:
            if headset.wait_for_robot(15, 0.3):
                seen.extend(headset.run(targets))
        except BaseException as exc:  # shown by the test (a thread's exception would only be a warning)
            traceback.print_exc()
            seen.append(exc)

    th = threading.Thread(target=side, daemon=True)
    th.start()
    pid = robot_pid or person.participant_id
    lp = connect(pid, 15, hold_s=0.25)  # the shared test machine may be busy: wait longer for a stream
    lines = []
    lp.objects = person_objects(lp)
    filt = live_filter(lp.objects, fitted, person_calibration(lp), "bf")
    try:
        # the blocks asked for planned first, as a session plans its scene while it starts
        with PickWorker(lp.objects, 0, PLANNING, cache=False, warm=targets) as worker:
            worker.wait_warm(60)
            # the robot's stream only now, as mrfetch live creates it: the person's side starts
            # the session when it appears, and a busy machine may take seconds to plan
            events = RobotEvents(pid, say=lines.append)
            lp.on_error = events.error
            for o in observers:
                if hasattr(o, "waypoints"):  # a SessionView takes the worker's planned waypoints
                    o.waypoints = worker.publish_guess
            result = run_session(lp, filt, ThresholdPolicy(0.85), events, worker, model="bf", config=CONFIG,
                                 record=record, say=lines.append, observers=observers)
    finally:
        lp.close()
        headset.stop()
    th.join(15)
    return result, seen, headset, lp


def test_a_live_session_gets_interact_s_outcomes_events_and_recording(small, fitted, tmp_path):
    table = _table(small)
    targets = [table[3]["object_id"], table[5]["object_id"]]
    person = QuickPerson(table, _pid("lv1"))
    result, seen, headset, lp = _run(fitted, person, targets, record=tmp_path / "rec")
    assert result.ended == "session_end" and result.errors == [] and result.malformed == 0
    assert [o.outcome for o in result.outcomes] == ["handed_over", "handed_over"]
    # the same person through interact's loop, with the same table and planner seed
    ref_person = QuickPerson(table, _pid("lv1"))
    with ScenePicks(lp.objects, 0, PLANNING, cache=False) as picks:
        filt = live_filter(lp.objects, fitted, person_calibration(ref_person), "bf")
        ref = [run_request(ref_person, filt, Robot(picks), ThresholdPolicy(0.85), request_id=r, target_id=t,
                           config=CONFIG) for r, t in enumerate(targets)]
    for live, want in zip(result.outcomes, ref):
        assert live.outcome == want.outcome
        assert [(p.object_id, p.t) for p in live.previews] == [(p.object_id, p.t) for p in want.previews]
        assert live.time_to_handover_s == pytest.approx(want.time_to_handover_s, abs=0.3), \
            [(o.end_t, o.execution_s, o.handover_end_t, o.onset_s,
              [(p.t, p.start, p.end, p.answer_t) for p in o.previews]) for o in (live, want)]
    records = result.summary()["per_request"]
    assert [(r["request_id"], r["outcome"], r["handed_over_id"]) for r in records] == \
        [(0, "handed_over", targets[0]), (1, "handed_over", targets[1])]
    # the robot's events as the person's side received them
    kinds = [e.get("event") for e in headset.events]
    assert kinds.count("guess") == 2 and kinds.count("handover") == 2
    guess = next(e for e in headset.events if e.get("event") == "guess")
    assert set(guess) == {"event", "request_id", "attempt", "object_id", "belief", "preview_start", "preview_end",
                          "waypoints"}
    assert guess["object_id"] == targets[0] and guess["preview_start"] == pytest.approx(ref[0].previews[0].start)
    assert len(guess["waypoints"]) > 2 and all(len(q) == 7 for q in guess["waypoints"])
    beliefs = [e for e in headset.events if e.get("event") == "belief"]
    assert beliefs and all(len(e["top"]) == 5 for e in beliefs)
    assert len(beliefs) <= 10 * result.wall_s + 2  # at most 10 a second
    assert [s.reason for s in seen] == ["confirmed", "confirmed"]
    # the recording: the person's rows, as they were sent
    rec = read_dataset(tmp_path / "rec")
    assert len(rec.datapoints) == len(person.log)
    for i, row in enumerate(person.log):
        got = rec.datapoints.row(i)
        assert (got["request_id"], got["t"], got["speech_text"]) == (row["request_id"], row["t"], row["speech_text"])
        assert got["right_pointing"] == row["right_pointing"]
        assert got["right_tip_x"] == pytest.approx(row["right_tip_x"], nan_ok=True)


def test_live_view_follows_the_session_off_the_loop(small, fitted):
    """``mrfetch live --view``: the session's rows, guesses and answers reach the page."""
    table = _table(small)
    targets = [table[3]["object_id"]]
    view = SessionView(port=0, say=lambda s: None)
    try:
        result, seen, headset, lp = _run(fitted, QuickPerson(table, _pid("lv7")), targets, observers=[view])
        assert [o.outcome for o in result.outcomes] == ["handed_over"]
        assert result.errors == []  # none from the view either (an observer that raises is reported)
        state = view.view.wait_idle(60)
        assert state is not None and state["rejected"] == 0
        assert state["applied"] >= result.outcomes[0].n_rows + 2  # every row, the guess and its answer
        assert state["top"] == targets[0]  # the page's belief panel names the handed-over block
        with urllib.request.urlopen(view.view.url, timeout=30) as page:
            assert page.status == 200 and b"<html" in page.read(4096).lower()
    finally:
        view.close()


def test_a_feedback_answer_decides_where_the_person_says_nothing(small, fitted):
    """The spec's explicit answer: a ``feedback`` sample, the person silent after the preview."""
    table = _table(small)
    targets = [table[3]["object_id"]]
    result, seen, headset, lp = _run(fitted, ButtonPerson(table, _pid("lv8")), targets)
    (outcome,) = result.outcomes
    assert outcome.outcome == "handed_over" and outcome.handed_over_id == targets[0]
    shown = outcome.previews[-1]
    assert (shown.heard, shown.heard_from) == ("yes", EXPLICIT)  # heard from the button, not from speech


def test_a_stream_that_vanishes_is_a_tracking_loss_with_an_error_and_the_session_goes_on(small, fitted, tmp_path):
    headset_of = []

    def fault(r, t):
        if r == 0 and t >= 1.0 and LEFT in headset_of[0].outlets:
            del headset_of[0].outlets[LEFT]

    table = _table(small)
    person = QuickPerson(table, _pid("lv2"), fault=fault, left=True)
    with _headsets(headset_of):
        result, _, _, _ = _run(fitted, person, [table[3]["object_id"], table[5]["object_id"]],
                               record=tmp_path / "rec")
    assert [o.outcome for o in result.outcomes] == ["handed_over", "handed_over"]
    assert any("lost stream mrfetch.left" in e for e in result.errors)
    assert result.events.get("error", 0) >= 1
    dp = read_dataset(tmp_path / "rec").datapoints
    before = (dp["request_id"] == 0) & (dp["t"] < 0.9)
    after = (dp["request_id"] == 1) | (dp["t"] > 1.5)
    assert (dp["left_tip_x"][before] == -0.4).all()
    assert after.any() and all(math.isnan(v) for v in dp["left_tip_x"][after])


def test_a_lost_session_stream_interrupts_the_request_and_keeps_the_recording(small, fitted, tmp_path):
    headset_of = []

    def fault(r, t):
        if r == 0 and t >= 1.0 and SESSION in headset_of[0].outlets:
            del headset_of[0].outlets[SESSION]

    table = _table(small)
    person = QuickPerson(table, _pid("lv4"), fault=fault)
    with _headsets(headset_of):
        result, _, _, _ = _run(fitted, person, [table[3]["object_id"], table[5]["object_id"]],
                               record=tmp_path / "rec")
    assert result.ended == "lost"
    assert [o.outcome for o in result.outcomes] == ["interrupted"]
    assert any("lost the session stream" in e for e in result.errors)
    rec = read_dataset(tmp_path / "rec")
    assert set(rec.datapoints["request_id"]) == {0} and 0 < len(rec.datapoints) <= len(person.log)
    assert main(["validate", str(tmp_path / "rec")]) == 0


def test_a_malformed_session_sample_is_an_error_event_counted_and_skipped(small, fitted):
    headset_of = []
    sent = []

    def fault(r, t):
        if r == 0 and t >= 1.0 and not sent:
            out = headset_of[0].outlets[SESSION]
            out.push_sample(["{not json"])
            out.push_sample([json.dumps({"event": "bogus"})])
            sent.append(t)

    table = _table(small)
    person = QuickPerson(table, _pid("lv5"), fault=fault)
    with _headsets(headset_of):
        result, _, _, _ = _run(fitted, person, [table[3]["object_id"]])
    assert result.malformed == 2
    assert sum("malformed session sample" in e for e in result.errors) == 2
    assert [o.outcome for o in result.outcomes] == ["handed_over"]


def test_two_participants_on_one_machine_are_kept_apart_by_desc_participant(small, fitted):
    mine, other = _table(small, 1), _table(small, 0)
    person = QuickPerson(mine, _pid("lv6b"))
    # another person's streams, newer than this one's, on the same machine
    stranger = Headset(QuickPerson(other, _pid("lv6a")), say=lambda s: None)
    result, _, _, lp = _run(fitted, person, [mine[2]["object_id"]])
    del stranger
    assert [o["object_id"] for o in lp.objects] == [o["object_id"] for o in mine]
    assert [(o.participant_id, o.outcome, o.handed_over_id) for o in result.outcomes] == \
        [(_pid("lv6b"), "handed_over", mine[2]["object_id"])]


def test_ctrl_c_ends_the_session_cleanly_keeping_the_recording(small, fitted, tmp_path):
    def fault(r, t):
        if r == 0 and t >= 1.0 and not fired:
            fired.append(t)
            _thread.interrupt_main()

    fired = []
    table = _table(small)
    person = QuickPerson(table, _pid("lv9"), fault=fault)
    result, _, _, _ = _run(fitted, person, [table[3]["object_id"]], record=tmp_path / "rec")
    assert result.ended == "interrupt"
    assert [o.outcome for o in result.outcomes] == ["interrupted"]
    assert len(read_dataset(tmp_path / "rec").datapoints) > 0


def test_live_exits_2_naming_the_streams_it_cannot_find(capsys):
    assert main(["live", "--participant", "nobody-here", "--wait", "0.5"]) == 2
    err = capsys.readouterr().err
    assert "mrfetch.head" in err and "mrfetch.session" in err and "nobody-here" in err
