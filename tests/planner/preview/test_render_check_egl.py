"""The EGL renderer (PyBullet's eglRenderer plugin; Mesa's software llvmpipe on a machine
without a GPU) against the TinyRenderer: the same scene within the documented PSNR, the
markers on their blocks, and mrfetch's golden manifest passing at the cross-renderer
tolerance.

CI sets MRFETCH_TEST_EGL=1 (.ci/run), so a missing EGL fails there; elsewhere a machine
without EGL skips these tests and says why.  Everything EGL runs in one subprocess, since
a broken driver can crash the interpreter.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from planner.preview import compare

ROOT = Path(__file__).parents[3]
REQUIRED = os.environ.get("MRFETCH_TEST_EGL") == "1"
pytestmark = pytest.mark.slow  # an optional renderer, about a minute: .ci/run's second step runs it

_EGL_SCRIPT = r"""
import json, sys, tempfile
from pathlib import Path
import numpy as np
from demo.cli import main
from demo.participants.scene import make_scene
from planner import World, preview as pv
from planner.preview import compare
from planner.preview.backdrop import backdrop
from tests.planner.preview.pixels import ik_plan

out = {}
rows = make_scene(np.random.default_rng(0), "p00")
head = pv.nominal_head_pose((0.0, 0.0, 0.0))
with World(rows) as w:
    try:
        pv.PreviewStage(w, renderer="egl").close()
    except RuntimeError as exc:
        print(json.dumps({"no_egl": str(exc)}))
        raise SystemExit(0)
    # Bodies drawn: on the pixels where the TinyRenderer drew the blocks and the arm, EGL's
    # mean error against it is well under that of the bare room.
    kw = dict(guess_id="o01", target_id="o00", camera="overview", size=(160, 120), show_overlays=False)
    with pv.PreviewStage(w, renderer="egl") as stage:
        egl = pv.render_preview(stage, **kw)
    with pv.PreviewStage(w) as stage:
        tiny = pv.render_preview(stage, **kw)
        cam = pv.make_camera("overview", size=(160, 120))
        body = stage.capture_scene(cam)[2] >= 0
        room = backdrop(stage.table_boxes, cam)
    err = lambda img: float(np.abs(img[body].astype(int) - tiny[body]).mean())
    out["bodies"] = {"psnr": compare.psnr(egl, tiny), "egl_err": err(egl), "room_err": err(room)}
    # Full previews (overlay, markers, path) in both views, each the first render of its stage.
    beliefs = {"o06": 0.62, "o07": 0.21, "o03": 0.07}
    for camera in pv.CAMERAS:
        kw = dict(guess_id="o06", target_id="o03", beliefs=beliefs, speech_text="the small green one",
                  head_pose=head, camera=camera, size=(320, 240))
        images = {}
        for renderer in ("tiny", "egl"):
            with pv.PreviewStage(w, renderer=renderer) as stage:
                images[renderer] = pv.render_preview(stage, **kw)
                exclude = compare.marker_exclusions(w, **kw)
                marks = compare.check_markers(images[renderer], pv.make_camera(camera, head_pose=head, size=(320, 240)),
                                              w, guess_id="o06", target_id="o03", exclude=exclude)
                if renderer == "egl":
                    out[camera] = {"markers": [[m.ok, m.describe()] for m in marks]}
        out[camera]["psnr"] = compare.psnr(images["egl"], images["tiny"])
    # A stage's later renders equal its first: each view rendered by a stage that has already
    # rendered the other view with a plan (ghost arms made after its first render) and a clip,
    # against the same view as the first render of a fresh stage (bullet3 issue 3318: with the
    # plugin in two clients of one process, bodies made in one changed what the other drew).
    plan = ik_plan(w, "o01")
    kw = dict(guess_id="o01", target_id="o00", head_pose=head, size=(160, 120))
    first = {}
    for camera in pv.CAMERAS:
        with pv.PreviewStage(w, renderer="egl") as stage:
            first[camera] = pv.render_preview(stage, camera=camera, **kw)
    later = {}
    with pv.PreviewStage(w, renderer="egl") as stage:
        for camera in pv.CAMERAS:
            other = "overview" if camera == "first_person" else "first_person"
            pv.render_preview(stage, camera=other, plan=plan, **kw)
            list(pv.clip_frames(stage, plan, frames=2, camera=other, **kw))
            later[camera] = pv.render_preview(stage, camera=camera, **kw)
    out["later_render_psnr"] = {camera: compare.psnr(later[camera], first[camera]) for camera in pv.CAMERAS}
# mrfetch's golden manifest, rendered with EGL, against the TinyRenderer's references.
manifest = Path(sys.argv[1])
text = manifest.read_text(encoding="utf-8")
assert text.count('renderer = "tiny"') == 1, "the golden manifest sets its renderer once, in [defaults]"
text = text.replace('renderer = "tiny"', 'renderer = "egl"\nmin_psnr = %r' % compare.CROSS_RENDERER_MIN_PSNR_DB)
egl_manifest = manifest.parent / ".egl_renders_test.toml"
try:
    egl_manifest.write_text(text, encoding="utf-8")
    import contextlib, io
    buf = io.StringIO()
    with tempfile.TemporaryDirectory() as tmp, contextlib.redirect_stdout(buf):
        rc = main(["render", "--check", str(egl_manifest), "--out", tmp])
finally:
    egl_manifest.unlink(missing_ok=True)
out["manifest"] = {"rc": rc, "lines": buf.getvalue().splitlines()}
print("RESULT", json.dumps(out))
"""


@pytest.fixture(scope="module")
def egl():
    res = subprocess.run([sys.executable, "-c", _EGL_SCRIPT, str(ROOT / "tests" / "golden" / "renders.toml")],
                         capture_output=True, text=True, timeout=280, cwd=ROOT,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    lines = [s for s in res.stdout.splitlines() if s.startswith(("RESULT ", '{"no_egl"'))]
    problem = None
    if res.returncode != 0 or not lines:
        problem = f"the EGL subprocess failed (exit {res.returncode}): {res.stderr[-1500:]}"
    elif lines[-1].startswith('{"no_egl"'):
        problem = f"EGL is not available: {json.loads(lines[-1])['no_egl']}"
    if problem is not None:
        if REQUIRED:
            pytest.fail(f"MRFETCH_TEST_EGL=1 but {problem}")
        pytest.skip(f"{problem} (CI runs this with MRFETCH_TEST_EGL=1)")
    return json.loads(lines[-1].removeprefix("RESULT "))


def test_egl_draws_the_same_scene(egl):
    b = egl["bodies"]
    assert b["psnr"] > compare.CROSS_RENDERER_MIN_PSNR_DB  # same geometry, different lighting model
    assert b["egl_err"] < 0.75 * b["room_err"]  # EGL drew the blocks and the arm, not just the room


@pytest.mark.parametrize("camera", ["first_person", "overview"])
def test_egl_agrees_with_tiny_within_the_documented_psnr_with_the_markers_in_place(egl, camera):
    assert egl[camera]["psnr"] >= compare.CROSS_RENDERER_MIN_PSNR_DB, egl[camera]
    assert all(ok for ok, _ in egl[camera]["markers"]), egl[camera]["markers"]


def test_the_golden_manifest_passes_on_egl_at_the_cross_renderer_tolerance(egl):
    m = egl["manifest"]
    assert m["rc"] == 0, "\n".join(m["lines"])
    assert all(s.startswith("PASS ") for s in m["lines"][:-1]) and len(m["lines"]) >= 4


# The same renderer in the same process: 57-59 dB with llvmpipe (a few pixels at shadow edges
# differ once ghost arms exist).  The plugin's unlit first two images of a client give 38 dB
# and two clients in a stage gave 30 dB, both under it.
SAME_STAGE_MIN_PSNR_DB = 50.0


@pytest.mark.parametrize("camera", ["first_person", "overview"])
def test_a_later_egl_render_of_a_stage_equals_its_first(egl, camera):
    assert egl["later_render_psnr"][camera] >= SAME_STAGE_MIN_PSNR_DB, egl["later_render_psnr"]
