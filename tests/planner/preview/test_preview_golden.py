"""The overall look: a golden first-person preview with every element, compared by PSNR.

Regenerate the golden image (after an intended change of the look):
    PYTHONPATH=. python tests/planner/preview/test_preview_golden.py --regenerate-golden
"""
from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from demo.participants.scene import make_scene
from planner import World
from planner import preview as pv
from tests.planner.preview.pixels import SMALL, ik_plan

ROOT = Path(__file__).parents[3]
GOLDEN = ROOT / "tests" / "golden" / "preview_first_person.png"
GOLDEN_MIN_PSNR_DB = 35.0  # identical on one machine; margin for other CPUs and builds


def golden_image(stage, rows, plan) -> np.ndarray:
    beliefs = {r["object_id"]: 0.01 for r in rows}
    beliefs.update({rows[6]["object_id"]: 0.62, rows[7]["object_id"]: 0.21, rows[3]["object_id"]: 0.07})
    return pv.render_preview(stage, guess_id=rows[6]["object_id"], target_id=rows[3]["object_id"], plan=plan,
                             beliefs=beliefs, speech_text="please give me the small green one",
                             head_pose=pv.nominal_head_pose((0.0, 0.0, 0.0)), size=SMALL, threshold=0.85)


def test_golden_image(stage, rows, plan):
    img = golden_image(stage, rows, plan)
    golden = pv.load_png(GOLDEN)
    assert cv2.PSNR(img, golden) >= GOLDEN_MIN_PSNR_DB, (
        "preview differs from tests/golden; if intended: "
        "PYTHONPATH=. python tests/planner/preview/test_preview_golden.py --regenerate-golden")
    # The tolerance is tight enough to notice a missing marker.
    no_guess = pv.render_preview(stage, guess_id=None, target_id=rows[3]["object_id"], plan=plan,
                                 head_pose=pv.nominal_head_pose((0.0, 0.0, 0.0)), size=SMALL)
    assert cv2.PSNR(no_guess, golden) < GOLDEN_MIN_PSNR_DB


def test_png_round_trip(tmp_path, stage, rows):
    img = pv.render_preview(stage, guess_id=rows[0]["object_id"], target_id=None, size=(64, 48))
    path = pv.save_png(tmp_path / "sub" / "a.png", img)
    np.testing.assert_array_equal(pv.load_png(path), img)
    assert [f.name for f in path.parent.iterdir()] == ["a.png"]  # written beside, then renamed
    with pytest.raises(ValueError, match="uint8"):
        pv.save_png(tmp_path / "b.png", img.astype(float))


def _regenerate_golden() -> None:
    rows = make_scene(np.random.default_rng(0), "p00")
    with World(rows) as world, pv.PreviewStage(world) as stage:
        img = golden_image(stage, rows, ik_plan(world, rows[6]["object_id"]))
    print(pv.save_png(GOLDEN, img))


if __name__ == "__main__":
    if sys.argv[1:] == ["--regenerate-golden"]:
        _regenerate_golden()
    else:
        print(__doc__)

