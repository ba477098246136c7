"""``mrfetch render --compare / --update`` (demo/cli/render.py): a recoloured block fails
with a diff image on that block, markers on the wrong blocks fail, a reference is written
only on purpose, bad input exits 2, and renders are byte-identical run to run."""
from __future__ import annotations

import csv
import hashlib
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from demo.cli import main
from demo.cli import render as render_cli
from fusion.data.head_pose import head_pose_from_row
from fusion.data.reader import read_dataset
from planner import World
from planner import preview as pv
from planner.preview import compare
from planner.preview.camera import box_corners
from robot_assets import catalog

ROOT = Path(__file__).parents[3]
HANDMADE = ROOT / "tests" / "data" / "handmade"
REF = ROOT / "tests" / "golden" / "handmade_alice_r0_first_person.png"  # alice r0: target a1, guess a2
ARGS = ["--participant", "alice", "--request", "0", "--decision", "wizard", "--frames", "0"]


def render(folder, out, *extra) -> int:
    return main(["render", str(folder), *ARGS, "--out", str(out), *extra])


def verdict(printed: str) -> str:
    (line,) = [s for s in printed.splitlines() if s.startswith(("PASS ", "FAIL ", "UPDATED "))]
    return line


def digest(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def recoloured_copy(tmp_path, object_id: str, colour: str) -> Path:
    folder = tmp_path / "recoloured"
    shutil.copytree(HANDMADE, folder)
    with open(HANDMADE / "objects.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert any(r["object_id"] == object_id for r in rows)
    for r in rows:
        if r["object_id"] == object_id:
            r["colour"] = colour
    with open(folder / "objects.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return folder


def projected_box(object_id: str, size) -> np.ndarray:
    """(H, W) bool: the block's bounding box as the reference's camera sees it (the
    decision row's head pose), computed from objects.csv and the catalogue alone."""
    ds = read_dataset(HANDMADE)
    k = next(int(i) for i in ds.requests.of_participant("alice") if int(ds.requests.request_id[i]) == 0)
    row = ds.request_rows(k).row(render_cli.wizard_first_decision(ds, k).row)
    cam = pv.make_camera("first_person", head_pose=head_pose_from_row(row), size=size)
    objects = ds.objects_of("alice")
    with World([objects.row(i) for i in range(len(objects))]) as world:
        pos, _ = world.object_pose(object_id)
        geo = world.geometry_of(object_id)
    r = geo.footprint_radius
    corners = box_corners((pos[0] - r, pos[1] - r, 0.0), (pos[0] + r, pos[1] + r, geo.height + catalog.STUD_HEIGHT))
    hull = cv2.convexHull(np.round(pv.project(cam, corners) - 0.5).astype(np.int32))
    mask = np.zeros((size[1], size[0]), np.uint8)
    cv2.fillConvexPoly(mask, hull, 1)
    return mask.astype(bool)


def test_a_recoloured_block_fails_with_a_diff_on_that_block(tmp_path, capsys):
    before = digest(REF)
    folder = recoloured_copy(tmp_path, "a3", "yellow")  # the blue cylinder, neither target nor guess
    out = tmp_path / "out"
    assert render(folder, out, "--compare", str(REF)) == render_cli.EXIT_MISMATCH
    line = verdict(capsys.readouterr().out)
    psnr = float(re.search(r"PSNR ([\d.]+) dB <", line).group(1))
    assert line.startswith("FAIL alice r0 first_person: PSNR ") and psnr < compare.DEFAULT_MIN_PSNR_DB
    assert "ring" in line and "guess" in line and ", on " not in line  # the markers are still right
    diff_path = out / "alice_r0_first_person_diff.png"
    assert f"diff {diff_path}" in line
    diff = pv.load_png(diff_path)
    highlighted = np.all(diff == compare.HIGHLIGHT_RGB, axis=2)
    box = projected_box("a3", (320, 240))
    near_box = cv2.dilate(box.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    assert highlighted.sum() > 100
    assert highlighted[near_box].sum() >= 0.97 * highlighted.sum()  # the changes sit on that block
    assert highlighted[box].sum() >= 0.3 * box.sum()  # and cover much of it
    assert digest(REF) == before  # the reference is never updated implicitly


def test_markers_drawn_on_the_wrong_blocks_fail(tmp_path, capsys, monkeypatch):
    """A preview that swaps target and guess (ring on a2, cylinder on a1): the command's
    geometric check names the blocks they are on, and --update refuses to write it."""
    original = pv.render_preview

    def swapped(stage, *, guess_id, target_id, **kw):
        return original(stage, guess_id=target_id, target_id=guess_id, **kw)

    monkeypatch.setattr(pv, "render_preview", swapped)
    assert render(HANDMADE, tmp_path / "out", "--compare", str(REF)) == render_cli.EXIT_MISMATCH
    line = verdict(capsys.readouterr().out)
    assert re.search(r"ring [^;]*\bon a2\b", line) and re.search(r"guess [^;]*\bon a1\b", line)
    new_ref = tmp_path / "new.png"
    assert render(HANDMADE, tmp_path / "out", "--update", str(new_ref), "--size", "320x240") == render_cli.EXIT_MISMATCH
    assert "not written" in verdict(capsys.readouterr().out) and not new_ref.exists()


def test_compare_passes_on_its_reference_and_update_writes_one_on_purpose(tmp_path, capsys):
    out = tmp_path / "out"
    assert render(HANDMADE, out, "--compare", str(REF)) == render_cli.EXIT_PASS
    line = verdict(capsys.readouterr().out)
    assert line.startswith("PASS alice r0 first_person: PSNR inf dB (identical")
    assert sorted(f.name for f in out.iterdir()) == [  # renders as without --compare, plus the diff
        "alice_r0_first_person.png", "alice_r0_first_person_diff.png", "alice_r0_overview.png"]
    new_ref = tmp_path / "refs" / "alice.png"
    assert render(HANDMADE, out, "--update", str(new_ref), "--size", "320x240") == render_cli.EXIT_PASS
    assert verdict(capsys.readouterr().out).startswith(f"UPDATED {new_ref}: ring ")
    assert digest(new_ref) == digest(REF)  # the same render, the same bytes
    assert [f.name for f in new_ref.parent.iterdir()] == ["alice.png"]  # written beside, then renamed
    # The view and the size follow the reference.
    assert render(HANDMADE, out, "--view", "overview", "--compare", str(REF)) == render_cli.EXIT_MISMATCH
    assert "FAIL alice r0 overview" in capsys.readouterr().out


def test_bad_input_exits_2(tmp_path, capsys):
    out = tmp_path / "out"
    missing = tmp_path / "missing.png"
    assert render(HANDMADE, out, "--compare", str(missing)) == render_cli.EXIT_BAD_INPUT
    assert "no reference image" in capsys.readouterr().out and not missing.exists()
    assert render(HANDMADE, out, "--compare", str(REF), "--size", "160x120") == render_cli.EXIT_BAD_INPUT
    assert "is 320x240 but the render is 160x120" in capsys.readouterr().out
    (tmp_path / "bad.png").write_bytes(b"not a png")
    assert render(HANDMADE, out, "--compare", str(tmp_path / "bad.png")) == render_cli.EXIT_BAD_INPUT
    assert "could not read" in capsys.readouterr().out
    assert main(["render", str(HANDMADE), "--participant", "nobody", "--request", "0", "--compare",
                 str(REF)]) == render_cli.EXIT_BAD_INPUT
    assert "no participant 'nobody'" in capsys.readouterr().out
    assert main(["render", "--participant", "alice", "--request", "0"]) == render_cli.EXIT_BAD_INPUT
    assert "missing DATASET" in capsys.readouterr().out
    assert render(HANDMADE, out, "--update") == render_cli.EXIT_BAD_INPUT
    assert "--update needs the reference's path" in capsys.readouterr().out
    for extra in (["--compare", str(REF), "--update", str(missing)], ["--min-psnr", "0"], ["--max-offset", "x"]):
        with pytest.raises(SystemExit) as exc:
            render(HANDMADE, out, *extra)
        assert exc.value.code == render_cli.EXIT_BAD_INPUT
    capsys.readouterr()
    assert not out.exists()  # nothing rendered on bad input


def test_renders_are_byte_identical_run_to_run(tmp_path):
    """Two processes, the same inputs and seed: the same PNG bytes, both views."""
    digests = []
    for run in ("a", "b"):
        res = subprocess.run([sys.executable, "-m", "demo.cli", "render", str(HANDMADE), *ARGS, "--size", "160x120",
                              "--out", str(tmp_path / run)], capture_output=True, text=True, timeout=240, cwd=ROOT,
                             env={**os.environ, "PYTHONPATH": str(ROOT)})
        assert res.returncode == 0, res.stdout + res.stderr[-2000:]
        digests.append({f.name: digest(f) for f in sorted((tmp_path / run).iterdir())})
    assert sorted(digests[0]) == ["alice_r0_first_person.png", "alice_r0_overview.png"]
    assert digests[0] == digests[1]
