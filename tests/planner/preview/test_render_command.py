"""``mrfetch render`` (demo/cli/render.py) on a simulated dataset: both PNGs and a
short clip, the first decision's guess, and the threshold marked on the bars."""
from __future__ import annotations

import pytest

from demo.cli import main
from demo.cli import render as render_cli
from demo.participants.simulate import simulate
from demo.participants.simulation_config import SimulationConfig
from fusion.data.reader import read_dataset
from fusion.data.writer import write_dataset
from planner import preview as pv
from tests.planner.preview.pixels import threshold_marks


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
    clips = list(out.glob(f"{pid}_r{rid}_clip.*"))
    if "no planned motion" not in printed:  # a guess the planner cannot reach gets no clip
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
