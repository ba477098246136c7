"""The installed ``mrfetch`` entry point, run from outside the checkout.

Every other test imports the source tree.  This one runs the console script that
``pip install`` put beside the interpreter, in an empty folder with no PYTHONPATH,
so that it imports the *installed* package: a module, a package-data file (the
URDFs, the meshes) or the entry point missing from the wheel fails here.  CI
installs non-editable (.ci/run); with an editable install the same commands run,
but they can only find a missing entry point, not a missing data file.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HANDMADE = ROOT / "tests" / "data" / "handmade"


def _entry_point() -> str:
    exe = Path(sys.executable).with_name("mrfetch")
    found = str(exe) if exe.is_file() else shutil.which("mrfetch")
    if not found:
        pytest.fail("no installed `mrfetch` entry point beside the interpreter: run `pip install .` first")
    return found


def _run(args, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["MPLBACKEND"] = "Agg"
    return subprocess.run([_entry_point(), *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


def test_installed_package_is_imported_from_outside_the_checkout(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run([sys.executable, "-c", "import demo, fusion, planner, robot_assets, json; print(json.dumps("
                          "[m.__file__ for m in (demo, fusion, planner, robot_assets)]))"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    files = [Path(f) for f in json.loads(out.stdout)]
    assert all(f.is_file() for f in files)
    assert not any(tmp_path in f.parents for f in files)


def test_installed_validate_reads_the_handmade_dataset(tmp_path):
    res = _run(["validate", str(HANDMADE)], tmp_path, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "valid mrfetch-dataset/1" in res.stdout


@pytest.mark.slow
def test_installed_demo_shows_a_wrong_guess_its_exclusion_and_the_right_one(tmp_path):
    # the default data: generated into (or read from) the same cache as the other tests use;
    # the default requests are the showcase (README): one right at once, two after wrong guesses
    res = _run(["demo", "--clip", "none", "--no-overview", "--no-execute", "--out", str(tmp_path / "out")],
               tmp_path)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert [r["request_id"] for r in summary["requests"]] == [0, 9, 14]
    answers = [[a["correct"] for a in r["attempts"]] for r in summary["requests"]]
    assert answers[0] == [True]
    assert all(a[-1] and not any(a[:-1]) and len(a) > 1 for a in answers[1:]), answers  # wrong, ..., right
    for r in summary["requests"][1:]:  # each wrong guess was excluded, and the request went on to the right one
        wrong = [a["object_id"] for a in r["attempts"][:-1]]
        assert f"excluded {', '.join(wrong)}" in res.stdout and r["attempts"][-1]["object_id"] == r["target_id"]
    pngs = sorted((tmp_path / "out").glob("*_first_person.png"))
    assert pngs and all(p.stat().st_size > 1000 for p in pngs)
