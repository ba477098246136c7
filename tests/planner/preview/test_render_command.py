"""``mrfetch render`` (demo/cli/render.py) on a simulated dataset: both PNGs and a
short clip, the first decision's guess, the guess and the target marked where they
are, a guess that cannot be planned, and the threshold marked on the bars."""
from __future__ import annotations

import numpy as np
import pytest

from demo.cli import main
from demo.cli import render as render_cli
from demo.participants.simulate import simulate
from demo.participants.simulation_config import SimulationConfig
from fusion.data.head_pose import head_pose_from_row
from fusion.data.reader import read_dataset
from fusion.data.writer import write_dataset
from fusion.evaluation.first_decision import FirstDecision
from planner import World, plan_pick
from planner import preview as pv
from tests.demo.scene_edits import moved_out_of_reach
from tests.planner.preview.pixels import threshold_marks
from tests.planner.preview.saved_marks import assert_marks_guess_and_target


def test_render_command_writes_the_first_wizard_decision(tmp_path, capsys):
    dataset, _ = simulate(SimulationConfig(participants=1, requests=1, calibration=False), seed=0)
    folder = write_dataset(dataset, tmp_path / "ds")
    ds = read_dataset(folder)
    pid, rid = ds.participants[0], int(ds.requests.request_id[0])
    dec = render_cli.wizard_first_decision(ds, 0)
    guesses = ds.request_rows(0)["wizard_guess_id"]
    assert guesses[dec.row] == dec.guess_id and all(g == "" for g in guesses[: dec.row])
    out = tmp_path / "out"
    # one participant: the default decision source falls back to the wizard
    rc = main(["render", str(folder), "--participant", pid, "--request", str(rid), "--out", str(out),
               "--size", "160x120", "--frames", "3"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert f"guess {dec.guess_id}" in printed
    for camera in pv.CAMERAS:
        img = pv.load_png(out / f"{pid}_r{rid}_{camera}.png")
        assert img.shape == (120, 160, 3)
    # Every block of the simulator's scenes is planned: the clip is always there.
    assert "no planned motion" not in printed
    clips = list(out.glob(f"{pid}_r{rid}_clip.*"))
    assert len(clips) == 1 and len(pv.read_clip(clips[0])) == 3
    assert main(["render", str(folder), "--participant", "nobody", "--request", "0", "--out", str(out)]) == 2
    assert "no participant 'nobody'" in capsys.readouterr().out


# Two one-request participants leave some event types without a temporal prior (reported, not scored).
@pytest.mark.filterwarnings("ignore::fusion.temporal.tp_model.TemporalPriorWarning")
def test_render_command_marks_its_threshold(tmp_path, capsys):
    """The wizard gives no beliefs; the filter (two participants) does, and its bars are
    marked at --threshold."""
    dataset, _ = simulate(SimulationConfig(participants=2, requests=1, calibration=False), seed=0)
    folder = write_dataset(dataset, tmp_path / "ds")
    pid, rid = dataset.participants[0], int(dataset.requests.request_id[0])
    out = tmp_path / "out"
    rc = main(["render", str(folder), "--participant", pid, "--request", str(rid), "--out", str(out),
               "--size", "320x240", "--frames", "0", "--threshold", "0.6"])
    assert rc == 0, capsys.readouterr().out
    assert "filter" in capsys.readouterr().out
    marks = threshold_marks(pv.load_png(out / f"{pid}_r{rid}_first_person.png"))
    assert marks and all(m == pytest.approx(0.6, abs=1.0 / 60) for m in marks)
    with pytest.raises(SystemExit):
        main(["render", str(folder), "--participant", pid, "--request", str(rid), "--threshold", "2"])
    assert "threshold must be in (0, 1]" in capsys.readouterr().err


def _twin_of_the_target(dataset, k, threshold):
    """A decision source for the tests: at row 0, the target's twin (a wrong guess)."""
    rows = dataset.request_rows(k)
    objects = dataset.objects_of(str(rows["participant_id"][0]))
    by_id = {objects.row(i)["object_id"]: objects.row(i) for i in range(len(objects))}
    t = by_id[str(rows["target_id"][0])]
    twin = next(o for o, r in by_id.items() if o != t["object_id"]
                and all(r[c] == t[c] for c in ("colour", "shape", "size")))
    # the first row whose first-person view shows both blocks (the person looks at the table), else row 0
    xyz = np.array([[by_id[o][c] for c in ("x", "y", "z")] for o in (t["object_id"], twin)], float)
    for row in range(len(rows)):
        head = head_pose_from_row(rows.row(row))
        if head is None:
            continue
        uv = pv.project(pv.make_camera("first_person", head_pose=head, size=(240, 180)), xyz)
        if np.all(np.isfinite(uv)) and np.all((uv > 30) & (uv < (210, 150))):
            break
    else:
        row = 0
    return FirstDecision(row, twin, {twin: 0.6, t["object_id"]: 0.3}, "test: the target's twin")


@pytest.fixture()
def one_request(tmp_path):
    dataset, _ = simulate(SimulationConfig(participants=1, requests=1, calibration=False), seed=0)
    return dataset, dataset.participants[0], int(dataset.requests.request_id[0])


def test_render_command_marks_the_guess_white_and_the_target_orange(one_request, tmp_path, capsys, monkeypatch):
    dataset, pid, rid = one_request
    monkeypatch.setitem(render_cli.DECISIONS, "twin", _twin_of_the_target)
    folder = write_dataset(dataset, tmp_path / "ds")
    out, size = tmp_path / "out", (240, 180)
    rc = main(["render", str(folder), "--participant", pid, "--request", str(rid), "--out", str(out),
               "--size", "240x180", "--frames", "3", "--decision", "twin"])
    assert rc == 0
    printed = capsys.readouterr().out
    dec = _twin_of_the_target(dataset, 0, 0.85)
    row = dataset.request_rows(0).row(dec.row)
    target, head = str(row["target_id"]), head_pose_from_row(row)
    assert f"guess {dec.guess_id}" in printed and dec.guess_id != target
    assert "no planned motion" not in printed
    objects = dataset.objects_of(pid)
    with World([objects.row(i) for i in range(len(objects))]) as world, pv.PreviewStage(world) as stage:
        plan = plan_pick(world, dec.guess_id, seed=0)  # the command's plan (seeded)
        for camera in pv.CAMERAS:
            img = pv.load_png(out / f"{pid}_r{rid}_{camera}.png")
            without = pv.render_preview(stage, guess_id=None, target_id=target, plan=plan, beliefs=dec.beliefs,
                                        speech_text=str(row.get("speech_text", "")), head_pose=head, camera=camera,
                                        size=size)
            cam = pv.make_camera(camera, head_pose=head, size=size)
            assert_marks_guess_and_target(img, without, cam, world, dec.guess_id, target)
    (clip,) = out.glob(f"{pid}_r{rid}_clip.*")
    assert len(pv.read_clip(clip)) == 3


def test_render_command_without_a_plan_says_so_and_writes_no_clip(one_request, tmp_path, capsys, monkeypatch):
    dataset, pid, rid = one_request
    monkeypatch.setitem(render_cli.DECISIONS, "twin", _twin_of_the_target)
    guess = _twin_of_the_target(dataset, 0, 0.85).guess_id
    folder = write_dataset(moved_out_of_reach(dataset, pid, [guess]), tmp_path / "ds")
    out = tmp_path / "out"
    rc = main(["render", str(folder), "--participant", pid, "--request", str(rid), "--out", str(out),
               "--size", "160x120", "--frames", "3", "--decision", "twin"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert f"no planned motion: unreachable: {guess}" in printed
    for camera in pv.CAMERAS:
        assert pv.load_png(out / f"{pid}_r{rid}_{camera}.png").shape == (120, 160, 3)
    assert not list(out.glob(f"{pid}_r{rid}_clip.*"))
