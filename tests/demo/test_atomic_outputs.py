"""Every file the commands write for another run to read is written atomically:
each write-mode open() lands on a temporary name (fusion.data.atomic) or inside
a temporary folder, never on the final path, which only a rename makes.

The commands run in-process with open() watched: simulate, evaluate --json
--markdown --sweep, calibrate --json, patterns --json, render, demo (with its
model cache), and the robot-cost plot.  (PNGs and clips that OpenCV writes from C
are not seen here; save_png and write_clip write them through the same helper.)
"""
from __future__ import annotations

import builtins
import io
import os
from pathlib import Path

import pytest

from demo.cli import main
from demo.loop.robot_cost import plot_robot_costs
from fusion.data.atomic import parse_temporary
from fusion.data.reader import read_dataset


@pytest.fixture
def opened_for_writing(monkeypatch):
    seen: list[Path] = []
    real = builtins.open

    def watching(file, mode="r", *args, **kwargs):
        if isinstance(file, (str, os.PathLike)) and any(c in mode for c in "wax+"):
            seen.append(Path(file).absolute())
        return real(file, mode, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", watching)
    monkeypatch.setattr(io, "open", watching)  # pathlib opens through io.open
    return seen


def _in_place(paths: list[Path], root: Path) -> list[str]:
    """Files under ``root`` opened for writing under their final name (lock files aside)."""
    bad = []
    for p in paths:
        if root not in p.parents or p.name.endswith(".lock"):
            continue
        if not any(parse_temporary(q.name) for q in [p, *p.parents] if root in q.parents):
            bad.append(str(p.relative_to(root)))
    return bad


@pytest.mark.filterwarnings("ignore::fusion.temporal.tp_model.TemporalPriorWarning")
@pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")
def test_command_outputs_are_written_beside_then_renamed(tmp_path, monkeypatch, opened_for_writing, capsys):
    monkeypatch.setenv("MRFETCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    ds, out = tmp_path / "ds", tmp_path / "out"
    assert main(["simulate", str(ds), "--participants", "3", "--requests", "3", "--objects", "8"]) == 0
    assert main(["evaluate", str(ds), "--models", "bf", "--quiet", "--json", str(out / "ev.json"),
                 "--markdown", str(out / "ev.md"), "--sweep", "--sweep-step", "0.2", "--out", str(out)]) == 0
    assert main(["calibrate", str(ds), "--json", str(out / "cal.json")]) == 0
    assert main(["patterns", str(ds), "--out", str(out), "--json", str(out / "patterns.json")]) == 0
    pid = read_dataset(ds).participants[0]
    assert main(["render", str(ds), "--participant", pid, "--request", "0", "--out", str(out / "render"),
                 "--size", "96x72", "--frames", "2"]) == 0
    assert main(["demo", "--dataset", str(ds), "--requests", "1", "--model", "bf", "--out", str(out / "demo"),
                 "--no-overview", "--no-execute", "--clip", "none"]) == 0
    robot = {"models": ["bf"], "n_participants": 3, "per_model": {"bf": {c: {k: {"mean": 1.0, "se": 0.1} for k in (
        "attempts", "wrong_robot_time_s", "robot_time_s", "accuracy_multi")} for c in ("plain", "with_robot")}}}
    plot_robot_costs(robot, out / "robot_cost.png")
    capsys.readouterr()
    written = {p.name for p in opened_for_writing}
    # the watch saw each kind of output (else this test would check nothing)
    for name in ("meta.json", "datapoints.csv", "truth.json", "ev.json", "ev.md", "sweep.png", "cal.json",
                 "patterns.json", "summary.json", "summary.md", "robot_cost.png"):
        assert any(parse_temporary(n) and parse_temporary(n)[0] == name for n in written) or name in written, name
    assert any(n.endswith(".pkl") for n in written)  # the demo's model cache
    assert any("_plan.npz" in n for n in written) or not list((out / "demo").glob("*_plan.npz"))
    assert _in_place(opened_for_writing, tmp_path) == []
