"""The closed-loop demo (demo/loop/session.py) and the robot's cost of guesses
(demo/loop/robot_cost.py).

The end-to-end case is constructed so that the first guess is wrong: a stub
temporal scorer adds strong evidence for the target's twin (same colour, shape
and size) at the request's first row, so the filter commits to the twin at once.
Checks: the twin is excluded and never guessed again, a second plan and preview
follow, the files agree with the summary, the session's decisions equal the
batched replay of the evaluation given the same busy times (the same exclusion
and blocking rule), and the cost model blocks decisions as stated.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from dataclasses import replace

from demo.loop import interactive_robot, robot_cost
from demo.loop.commit_policy import ThresholdPolicy
from demo.loop.fitting import fit_filter
from demo.loop.interactive_robot import RenderConfig
from demo.loop.session import REPLAYED, run_session
from demo.loop.session_report import SUMMARY_JSON, write_summary
from demo.participants.simulate import simulate
from demo.participants.simulation_config import SimulationConfig
from fusion.config import FilterConfig
from fusion.data.head_pose import head_pose_from_row
from fusion.filter.prepare import prepare_participant
from fusion.filter.replay import ReplayBatch, replay
from planner import PlanningError, panda
from planner import preview as pv
from tests.demo.scene_edits import moved_out_of_reach
from tests.planner.preview.pixels import threshold_marks
from tests.planner.preview.saved_marks import assert_marks_guess_and_target

NUDGE = 40.0  # log-likelihood added for the twin: belief ~1 after one row
ATTEMPT_KEYS = {"object_id", "t", "belief", "voluntary", "correct", "planning_time_s", "duration_s",
                "joint_path_length_rad", "ee_path_length_m", "preview_png"}
SMALL = dict(size=(240, 180), clip_frames=3)  # fast
PLANNING_S = 0.05  # a machine-independent timeline
LOOP = replace(REPLAYED, planning_time_s=PLANNING_S)


class Nudge:
    """A stand-in temporal scorer: adds NUDGE for object slots at given rows of the
    requests it sees ({request index in order seen: {row index: [slots]}}); records
    resolve() calls."""

    def __init__(self, n: int, at: dict[int, dict[int, int]]):
        self.n, self.at = n, {k: dict(v) for k, v in at.items()}
        self.seen = -1
        self.resolved: list[str] = []

    def reset(self):
        self.seen += 1
        self._row = 0

    def observe(self, t, row, points):
        ll = np.zeros(self.n)
        ll[self.at.get(self.seen, {}).get(self._row, [])] = NUDGE
        self._row += 1
        return ll

    def resolve(self, target_id):
        self.resolved.append(target_id)


def _twin(objects: list[dict], target: str) -> str:
    t = next(o for o in objects if o["object_id"] == target)
    twins = [o["object_id"] for o in objects if o["object_id"] != target
             and all(o[k] == t[k] for k in ("colour", "shape", "size"))]
    assert twins, "the simulator gives every block a twin"
    return twins[0]


@pytest.fixture(scope="module")
def small():
    ds, _ = simulate(SimulationConfig(participants=3, requests=2), seed=8)
    return ds


def _session_nudges(twin: str, target: str) -> dict[int, list[str]]:
    """Rows of the first request nudged, and for which objects: the twin at row 0 (the
    first guess, wrong) and again at row 1, with the target, while the robot is still
    busy with the first preview.  Only the twin's exclusion lets the target win then."""
    return {0: [twin], 1: [twin, target]}


@pytest.fixture(scope="module")
def session(small, tmp_path_factory):
    """The participant's two requests, the first nudged as :func:`_session_nudges`
    says: the second, right guess must wait for the answer to the first."""
    ds = small
    pid = ds.participants[0]
    filt = fit_filter(ds, pid, "bf")
    objs = filt.objects
    k0 = int(ds.requests.of_participant(pid)[0])
    target = str(ds.request_rows(k0)["target_id"][0])
    twin = _twin(objs, target)
    ids = [o["object_id"] for o in objs]
    nudges = {row: [ids.index(o) for o in oids] for row, oids in _session_nudges(twin, target).items()}
    filt.temporal = Nudge(len(objs), {0: nudges})
    out = tmp_path_factory.mktemp("demo")
    res = run_session(ds, pid, filt, out, requests=None, config=RenderConfig(**SMALL), loop=LOOP, model="bf",
                      cache=False)
    return ds, pid, filt, res, target, twin


def test_wrong_first_guess_is_excluded_and_a_second_plan_follows(session):
    ds, pid, filt, res, target, twin = session
    req = res.requests[0]
    assert req.target_id == target
    first, rest = req.previews[0], req.previews[1:]
    assert first.object_id == twin and not first.correct and first.voluntary and first.row == 0
    assert rest, "after the wrong guess disambiguation must go on"
    assert twin not in [a.object_id for a in rest]
    # The recording answers at once (the wrong guess is excluded at its commit, as in the
    # evaluation); while the preview plays no voluntary decision: the next one waits for its end.
    assert first.answer_t == first.t and first.heard == "no"
    answer = first.t + first.planning_time_s + first.duration_s
    assert first.end == pytest.approx(answer)
    k0 = int(ds.requests.of_participant(pid)[0])
    rows_t = ds.request_rows(k0)["t"]
    assert rows_t[1] < answer, "the target's nudge must come while the first preview plays"
    second = rest[0]
    assert second.object_id == target and second.correct and second.voluntary
    assert second.row == int(np.argmax(rows_t >= answer))  # the first row at or after the answer
    # Two plans, two previews, each a real file; plans saved beside them.
    assert len(req.previews) >= 2
    for a in req.previews:
        for f in (a.preview_png, a.plan_npz):
            assert f and Path(f).is_file() and Path(f).stat().st_size > 0
        assert a.duration_s > 0 and a.planning_time_s == PLANNING_S
    # Every attempt but the last is wrong, and the outcome follows the last one.
    assert all(not a.correct for a in req.previews[:-1])
    assert req.outcome == ("handed_over" if req.previews[-1].correct else "gave_up")
    if req.previews[-1].correct:
        assert req.execution["success"] and req.clip
    # The adaptation hook is told the confirmed block of each request once it is over.
    assert filt.temporal.resolved == [r.target_id for r in res.requests if r.previews and r.previews[-1].correct]
    assert filt.temporal.resolved


def test_summary_counts_and_shape_match_the_attempts(session, tmp_path):
    ds, pid, filt, res, target, twin = session
    js, md = write_summary(res)
    doc = json.loads(js.read_text())
    assert set(doc) >= {"requests", "session", "totals"}
    assert len(doc["requests"]) == len(res.requests) == 2
    n_att = n_wrong = 0
    for rd, req in zip(doc["requests"], res.requests):
        assert set(rd) >= {"participant_id", "request_id", "target_id", "outcome", "attempts"}
        assert rd["participant_id"] == pid and rd["target_id"] == req.target_id and rd["outcome"] == req.outcome
        assert rd["n_attempts"] == len(rd["attempts"]) == len(req.previews)
        assert rd["n_wrong"] == sum(not a["correct"] for a in rd["attempts"])
        n_att += len(rd["attempts"])
        n_wrong += rd["n_wrong"]
        for a in rd["attempts"]:
            assert set(a) >= ATTEMPT_KEYS
            assert isinstance(a["voluntary"], bool) and isinstance(a["correct"], bool)
            assert a["correct"] == (a["object_id"] == rd["target_id"])
            assert Path(a["preview_png"]).is_file()
            # the motion cost agrees with the plan saved beside the preview
            plan = np.load(a["plan_npz"])
            ee = np.linalg.norm(np.diff(plan["ee_path"], axis=0), axis=1).sum()
            assert a["ee_path_length_m"] == pytest.approx(ee, rel=1e-6)
            assert a["duration_s"] == pytest.approx(plan["times"][-1] - plan["times"][0], abs=1e-9)
        robot = sum(a["planning_time_s"] + a["duration_s"] for a in rd["attempts"]) + rd["execution_s"]
        assert rd["robot_time_s"] == pytest.approx(robot)
        assert rd["decision_time_s"] == pytest.approx(max(0.0, rd["attempts"][-1]["t"] - rd["onset_s"]))
    tot = doc["totals"]
    assert (tot["n_attempts"], tot["n_wrong"], tot["n_previews"]) == (n_att, n_wrong, n_att)
    assert doc["requests"][0]["attempts"][0]["object_id"] == twin
    text = md.read_text()
    assert text.count("_first_person.png)") == n_att


def test_saved_previews_mark_the_guess_white_and_the_target_orange(session):
    """The files the session wrote for its first (wrong) attempt: the white cylinder over
    the guessed twin, the orange ring around the target, in both views."""
    from planner import World

    ds, pid, filt, res, target, twin = session
    a = res.requests[0].previews[0]
    assert a.object_id == twin != target
    row = ds.request_rows(int(ds.requests.of_participant(pid)[0])).row(a.row)
    head = head_pose_from_row(row)
    saved = np.load(a.plan_npz)
    plan = SimpleNamespace(waypoints=saved["waypoints"], times=saved["times"], ee_path=saved["ee_path"])
    checked = []
    with World(filt.objects) as world, pv.PreviewStage(world) as stage:
        for camera, png in (("first_person", a.preview_png), ("overview", a.overview_png)):
            img = pv.load_png(png)
            assert img.shape == (SMALL["size"][1], SMALL["size"][0], 3)
            # The same preview without the guess: what the white cylinder whitened.
            without = pv.render_preview(stage, guess_id=None, target_id=target, plan=plan, beliefs=a.beliefs,
                                        speech_text=str(row.get("speech_text") or ""), head_pose=head,
                                        camera=camera, size=SMALL["size"], threshold=filt.config.threshold)
            cam = pv.make_camera(camera, head_pose=head, size=SMALL["size"])
            checked.append(assert_marks_guess_and_target(img, without, cam, world, twin, target))
    assert len(checked) == 2


def test_session_decisions_equal_the_evaluation_replay_with_the_same_busy_times(session):
    """The demo's exclusion (at the commit) and blocking rule are the replay's:
    given the busy time each commit cost, fusion.filter.replay.replay makes the same guesses."""
    ds, pid, filt, res, target, twin = session
    part = prepare_participant(ds, pid)
    batch = filt.model.batch([part])
    extra = np.zeros_like(batch.disc)
    for row, oids in _session_nudges(twin, target).items():
        extra[part.offsets[0] + row, [list(part.object_ids).index(o) for o in oids]] = NUDGE
    batch = batch.with_disc(extra)
    busy = {(r, a.object_id): a.robot_time_s for r, req in enumerate(res.requests) for a in req.previews}
    out = replay(batch, filt.config.threshold, busy_time=lambda r, s: busy[(r, part.object_ids[s])])
    got = [(r, a.t, a.object_id, a.voluntary, a.correct) for r, req in enumerate(res.requests) for a in req.previews]
    want = [(int(r), float(t), part.object_ids[s], bool(v), bool(c)) for r, t, s, v, c in
            zip(*(out.attempts[k] for k in ("request", "t", "slot", "voluntary", "correct")))]
    assert sorted(got) == sorted(want)
    beliefs = sorted(a.belief for req in res.requests for a in req.previews)
    np.testing.assert_allclose(beliefs, np.sort(out.attempts["belief"]), atol=1e-9)


def test_demo_plans_cost_what_the_evaluation_cost_model_says(session):
    ds, pid, filt, res, target, twin = session
    costs = robot_cost.scene_costs(filt.objects, robot_cost.RobotCostConfig(planning_time_s=0.05),
                                   execution_of={target})
    for req in res.requests:
        for a in req.previews:
            c = costs[a.object_id]
            assert (a.duration_s, a.ee_path_length_m, a.joint_path_length_rad) == pytest.approx(
                (c.duration_s, c.ee_path_length_m, c.joint_path_length_rad), rel=1e-9)
            assert a.robot_time_s == pytest.approx(c.busy_s)
    req = res.requests[0]
    assert req.execution["success"]  # physics' simulated time equals the estimate without physics
    assert costs[target].execution_s == pytest.approx(req.execution["sim_time_s"], abs=1e-6)


# -- the fault paths: a guess the robot cannot plan, a right guess it cannot pick, a failed way home
@pytest.fixture(scope="module")
def faults(small, tmp_path_factory):
    """The participant's two requests with the scene edited.  Request 1: its twin (the
    first, wrong guess, nudged at row 0) is out of reach, the target (nudged at row 1)
    is not; the way home after the handover fails (plan_home forced to).  Request 2:
    its target, nudged at row 0 (a right first guess), is out of reach."""
    pid = small.participants[0]
    k0, k1 = (int(k) for k in small.requests.of_participant(pid))
    target = str(small.request_rows(k0)["target_id"][0])
    objects = small.objects_of(pid)
    twin = _twin([objects.row(i) for i in range(len(objects))], target)
    target2 = str(small.request_rows(k1)["target_id"][0])
    assert target2 not in (target, twin), "the second request needs a target of its own"
    ds = moved_out_of_reach(small, pid, (twin, target2))
    filt = fit_filter(ds, pid, "bf")
    ids = [o["object_id"] for o in filt.objects]
    filt.temporal = Nudge(len(ids), {0: {0: [ids.index(twin)], 1: [ids.index(target)]}, 1: {0: [ids.index(target2)]}})
    home_calls = []

    def failing_home(world, start, seed=0, **kw):
        home_calls.append(np.array(start, float))
        raise PlanningError("timeout", "forced by the test")

    out = tmp_path_factory.mktemp("faults")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(interactive_robot, "plan_home", failing_home)  # the name the robot calls
        res = run_session(ds, pid, filt, out, requests=None, config=RenderConfig(**SMALL), loop=LOOP, model="bf",
                          cache=False)
    js, md = write_summary(res, {o["object_id"]: o for o in filt.objects})
    return dict(res=res, target=target, twin=twin, target2=target2, home_calls=home_calls,
                doc=json.loads(js.read_text()), md=md.read_text())


def test_a_guess_that_cannot_be_planned_is_recorded_counted_and_disambiguation_goes_on(faults):
    req = faults["res"].requests[0]
    twin, target = faults["twin"], faults["target"]
    first = req.previews[0]
    assert first.object_id == twin and not first.correct and first.row == 0
    assert first.plan_error.startswith("unreachable: ") and twin in first.plan_error
    assert first.planner == "" and first.plan_npz == ""
    assert (first.duration_s, first.ee_path_length_m, first.joint_path_length_rad) == (0.0, 0.0, 0.0)
    # The attempt costs its planning time; the participant answers at once, the robot is free after it.
    assert first.planning_time_s == PLANNING_S
    assert first.answer_t == first.t and first.end == pytest.approx(first.t + PLANNING_S)
    assert Path(first.preview_png).is_file() and Path(first.overview_png).is_file()
    # Counted, excluded, and the filter goes on to the target.
    assert req.n_wrong == 1 and len(req.previews) == 2
    second = req.previews[1]
    assert second.object_id == target and second.correct and not second.plan_error
    assert second.t >= first.end and Path(second.plan_npz).is_file()
    assert req.outcome == "handed_over" and req.execution["success"]


def test_a_failed_way_home_is_reported_and_the_session_goes_on(faults):
    req, req2 = faults["res"].requests
    assert req.return_home == {"error": "timeout: forced by the test"}
    # plan_home was asked once, from where the handover left the arm (not from home).
    (start,) = faults["home_calls"]
    assert np.abs(start - panda.HOME).max() > 0.1
    assert req2.previews, "the next request still runs"


def test_a_right_guess_that_cannot_be_planned_is_pick_failed(faults):
    req2 = faults["res"].requests[1]
    (a,) = req2.previews
    assert a.object_id == faults["target2"] and a.correct and a.plan_error.startswith("unreachable: ")
    assert req2.outcome == "pick_failed"
    assert req2.execution is None and req2.return_home is None and req2.clip == ""
    assert req2.robot_time_s == pytest.approx(PLANNING_S)


def test_the_summary_says_what_went_wrong(faults):
    doc, md = faults["doc"], faults["md"]
    r1, r2 = doc["requests"]
    assert r1["outcome"] == "handed_over" and r2["outcome"] == "pick_failed"
    assert r1["attempts"][0]["plan_error"].startswith("unreachable: ") and r1["attempts"][0]["plan_npz"] == ""
    assert r1["n_attempts"] == 2 and r1["n_wrong"] == 1
    assert r1["return_home"] == {"error": "timeout: forced by the test"}
    assert r2["attempts"][0]["plan_error"].startswith("unreachable: ") and r2["execution"] is None
    assert doc["totals"]["outcomes"] == {"handed_over": 1, "pick_failed": 1}
    assert doc["totals"]["n_attempts"] == 3 and doc["totals"]["n_wrong"] == 1
    # The Markdown says it in words: the failed plans, why the pick failed, the way home.
    lines = md.splitlines()
    rows = [ln for ln in lines if ln.startswith("| 1 |")]
    assert len(rows) == 2 and all("[unreachable: " in ln for ln in rows)
    outcome = [ln for ln in lines if ln.startswith("outcome: ")]
    assert len(outcome) == 2
    assert "return home failed (timeout: forced by the test)" in outcome[0]
    assert "outcome: pick_failed" in outcome[1] and "no plan for the right guess (unreachable: " in outcome[1]


def _batch(t, disc, target=0) -> ReplayBatch:
    t = np.asarray(t, float)
    n, N = disc.shape
    return ReplayBatch(participant_id=np.array(["p"], object), request_id=np.array([0]),
                       offsets=np.array([0, n]), t=t, dt=np.r_[0.0, np.diff(t)], cont=np.zeros((n, N)),
                       disc=disc, active=np.ones((1, N), bool), target=np.array([target]), onset=np.array([0.0]),
                       rate=np.array([1e-9]), object_ids=np.array([[f"o{i}" for i in range(N)]], object))


def test_busy_time_blocks_voluntary_decisions_in_the_cost_model():
    """Wrong guess of o1 at t=0 (robot busy 2.5 s), then o0 reaches the threshold at t=1:
    without the robot it is taken at t=1; with it, at the first row at or after t=2.5."""
    t = [0.0, 1.0, 2.0, 3.0, 4.0]
    disc = np.zeros((5, 3))
    disc[0, 1] = 10.0  # o1 ~ 1 at row 0 (wrong)
    disc[1, 0] = 20.0  # o0 (target) dominant from row 1
    costs = {f"o{i}": robot_cost.PickCost(f"o{i}", 0.5, d, 1.0, ee, 6.0) for i, (d, ee) in
             enumerate([(1.0, 0.4), (2.0, 0.7), (3.0, 0.9)])}
    busy = robot_cost.busy_time(costs, ["o0", "o1", "o2"])
    assert busy(0, 1) == pytest.approx(2.5)
    plain = replay(_batch(t, disc), 0.85)
    robot = replay(_batch(t, disc), 0.85, busy_time=busy)
    assert plain.attempts["t"].tolist() == [0.0, 1.0] and plain.attempts["slot"].tolist() == [1, 0]
    assert robot.attempts["t"].tolist() == [0.0, 3.0] and robot.attempts["slot"].tolist() == [1, 0]
    ids = ["o0", "o1", "o2"]
    rp = robot_cost.request_costs(plain, ids, costs, onset=np.array([0.0]))
    rr = robot_cost.request_costs(robot, ids, costs, onset=np.array([0.0]))
    for rc in (rp, rr):
        assert rc["n_attempts"][0] == 2 and rc["n_wrong"][0] == 1
        assert rc["wrong_robot_time_s"][0] == pytest.approx(2.5) and rc["wrong_ee_m"][0] == pytest.approx(0.7)
        assert rc["robot_time_s"][0] == pytest.approx(2.5 + 1.5 + 6.0)
    # Plain: the second commit came while the first preview still played (t=1 < 2.5),
    # so the robot starts it at 2.5 and the answer is at 4.0; with the robot: 3 + 1.5.
    assert rp["overlap"][0] == 1 and rr["overlap"][0] == 0
    assert rp["answer_time_s"][0] == pytest.approx(4.0) and rr["answer_time_s"][0] == pytest.approx(4.5)


def test_forced_final_guess_is_not_blocked():
    t = [0.0, 1.0, 2.0]
    disc = np.zeros((3, 2))
    disc[0, 1] = 10.0  # wrong voluntary guess at t=0; busy until t=100
    costs = {"o0": robot_cost.PickCost("o0", 0.0, 1.0, 1.0, 0.1, 5.0),
             "o1": robot_cost.PickCost("o1", 0.0, 100.0, 1.0, 0.1, 5.0)}
    out = replay(_batch(t, disc), 0.85, busy_time=robot_cost.busy_time(costs, ["o0", "o1"]))
    assert out.attempts["t"].tolist() == [0.0, 2.0] and out.attempts["voluntary"].tolist() == [True, False]
    assert out.multi_correct[0]


def test_evaluate_with_robot_tables_and_plot(small, tmp_path):
    from fusion.evaluation.folds import prepare

    prepared = prepare(small, FilterConfig())
    costs = robot_cost.participant_costs(small, config=robot_cost.RobotCostConfig(planning_time_s=0.05,
                                                                                  execution=False))
    busy_for = robot_cost.BusyTimeFor(costs)
    assert busy_for(prepared, 1)(0, 3) == pytest.approx(costs[prepared.participants[1]]
                                                        [prepared.parts[1].object_ids[3]].busy_s)
    res = robot_cost.evaluate_with_robot(small, prepared, ("bf",), FilterConfig(), costs=costs, progress=False)
    json.dumps(res)  # JSON-ready
    pm = res["per_model"]["bf"]
    assert pm["with_robot"]["overlap"]["mean"] == 0.0  # blocking makes overlapping commits impossible
    for cond in ("plain", "with_robot"):
        rows = res["per_participant"]["bf"][cond]
        assert len(rows) == 3
        assert pm[cond]["attempts"]["mean"] == pytest.approx(np.mean([r["attempts"] for r in rows]))
        assert pm[cond]["robot_time_s"]["mean"] >= pm[cond]["wrong_robot_time_s"]["mean"]
    from fusion.evaluation.runner import run_folds

    reused = robot_cost.evaluate_with_robot(small, prepared, ("bf",), FilterConfig(), costs=costs, progress=False,
                                            plain_results=run_folds(prepared, ("bf",), FilterConfig(), progress=False))
    assert reused["per_model"]["bf"] == pm
    text = robot_cost.format_table(res)
    assert "robot time on wrong" in text and "bf plain" in text
    png = robot_cost.plot_robot_costs(res, tmp_path / "robot.png")
    assert png.stat().st_size > 1000


def test_mrfetch_demo_cli(small, tmp_path, capsys):
    from demo.cli import main
    from fusion.data.writer import write_dataset

    folder = write_dataset(small, tmp_path / "ds")
    out = tmp_path / "session"
    stale = out / f"{small.participants[0]}_r9_a1_first_person.png"  # from an earlier, longer session
    stale.parent.mkdir(parents=True)
    stale.write_bytes(b"old")
    rc = main(["demo", "--dataset", str(folder), "--requests", "1", "--model", "bf", "--out", str(out),
               "--no-cache", "--no-overview", "--no-execute", "--threshold", "0.7"])
    assert rc == 0
    printed = capsys.readouterr().out
    doc = json.loads((out / SUMMARY_JSON).read_text())
    (req,) = doc["requests"]
    assert req["participant_id"] == small.participants[0] and req["attempts"]
    assert f"{small.participants[0]} request {req['request_id']}: target {req['target_id']}" in printed
    for a in req["attempts"]:
        assert Path(a["preview_png"]).is_file()
        assert a["object_id"] in printed
        # The previews' belief bars mark the session's threshold (0.7), not the filter's default.
        marks = threshold_marks(pv.load_png(a["preview_png"]))
        assert marks and all(m == pytest.approx(0.7, abs=1.0 / 120) for m in marks), marks
    assert not stale.exists()
    assert main(["demo", "--dataset", str(folder), "--participant", "nobody", "--out", str(out)]) == 2


def test_session_config_validation():
    with pytest.raises(ValueError, match="clip"):
        RenderConfig(clip="some")
    with pytest.raises(ValueError, match="threshold"):
        ThresholdPolicy(1.5)
    with pytest.raises(ValueError, match="planning_time_s"):
        robot_cost.RobotCostConfig(planning_time_s=-1.0)
    assert math.isnan(robot_cost.PickCost("o", 0.1, 0.0, 0.0, 0.0, math.nan, "unreachable").execution_s)


@pytest.mark.parametrize("model", ["bf+tp+oa", "bf+tp+oa*"])
def test_online_adaptation_in_the_session_equals_the_evaluation(tmp_path, model, monkeypatch):
    """BF+TP+OA and BF+TP+OA*: the session's live scorer adapts after each request
    exactly as the evaluation's batched model does (BF+TP+OA*: with the same
    adaptation chosen over the other participants), so the guesses and beliefs agree."""
    import warnings

    from fusion.config import Adaptation
    from fusion.evaluation.folds import fold_batches, prepare
    from fusion.temporal import tp_model
    from fusion.temporal.tp_model import TemporalPriorWarning

    if model == "bf+tp+oa*":
        # Four small participants choose no adaptation (every candidate ties), which
        # would not tell the chosen adaptation from any other: both paths are made to
        # choose a strong one (the choice itself is tested in tests/fusion/test_map_adapt.py).
        strong = Adaptation(1.0, ("means", "covariances"), True)
        monkeypatch.setattr(tp_model, "choose_adaptation", lambda *a, **k: (strong, {}))
    ds, _ = simulate(SimulationConfig(participants=4, requests=6), seed=2)
    pid = ds.participants[0]
    with warnings.catch_warnings():
        # Four small participants leave one event type without a prior (reported, not scored) in both paths.
        warnings.simplefilter("ignore", TemporalPriorWarning)
        filt = fit_filter(ds, pid, model)
        prepared = prepare(ds, FilterConfig())
        batches = fold_batches(prepared, 0, (model, "bf+tp"), FilterConfig())
    batch = batches[model]
    assert filt.temporal.model.gmms_, "some event type must be scored for this test to mean anything"
    assert not np.array_equal(batch.disc, batches["bf+tp"].disc), "the adaptation must change the evidence"
    cfg = RenderConfig(size=(160, 120), overview=False, clip="none", execute=False)
    res = run_session(ds, pid, filt, tmp_path, requests=None, config=cfg, loop=LOOP, model=model, cache=False)
    adapted = [n for n, g in filt.temporal.current.items() if g is not filt.temporal.model.gmms_[n]]
    assert adapted or not filt.temporal.adapt, "the priors must have been adapted after the requests"
    ids = list(prepared.parts[0].object_ids)
    busy = {(r, a.object_id): a.robot_time_s for r, req in enumerate(res.requests) for a in req.previews}
    out = replay(batch, filt.config.threshold, busy_time=lambda r, s: busy[(r, ids[s])])
    # The evaluation's OA learns from every request's target, the loop's from the block the
    # person confirmed: they agree up to the first request without a right guess.
    confirmed = [bool(req.previews) and req.previews[-1].correct for req in res.requests]
    upto = confirmed.index(False) if False in confirmed else len(confirmed) - 1
    assert upto >= 3, "the comparison must cover several adapted requests"
    got = sorted((r, a.t, a.object_id, a.voluntary, a.belief) for r, req in enumerate(res.requests)
                 for a in req.previews if r <= upto)
    want = sorted((int(r), float(t), ids[s], bool(v), float(b)) for r, t, s, v, b in
                  zip(*(out.attempts[k] for k in ("request", "t", "slot", "voluntary", "belief"))) if r <= upto)
    assert [g[:4] for g in got] == [w[:4] for w in want]
    np.testing.assert_allclose([g[4] for g in got], [w[4] for w in want], atol=1e-9)


def test_a_cached_model_is_reused_only_with_the_same_vocabulary(tmp_path, monkeypatch):
    from demo.participants.simulate import simulate_to
    from fusion.data.reader import read_dataset
    from fusion.filter.vocabulary import Vocabulary

    monkeypatch.setenv("MRFETCH_CACHE", str(tmp_path / "cache"))
    ds = read_dataset(simulate_to(tmp_path / "ds", SimulationConfig(participants=2, requests=2), seed=1))
    voc_file = tmp_path / "words.txt"
    voc_file.write_text("colour: red cherry\n", encoding="utf-8")
    other = Vocabulary.from_file(voc_file)

    def fit(**kw):
        said = []
        filt = fit_filter(ds, ds.participants[0], "bf", cache=True, progress=said.append, **kw)
        return filt, any("loaded from the cache" in s for s in said)

    assert not fit()[1] and fit()[1]  # fitted, then reused
    filt, loaded = fit(vocabulary=other)
    assert not loaded and filt.vocabulary is other  # another vocabulary: fitted anew, used live
    assert fit(vocabulary=other)[1]
