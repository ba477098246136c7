"""Headless pixel checks of the mixed-reality preview (TinyRenderer).

Markers and ghosts are located by differencing renders with and without them and
compared with projections computed here, independently of the renderer: closed
form pinhole geometry for the cameras, the world's own forward kinematics for
the arm.  A golden image guards the overall look.

Regenerate the golden image (after an intended change of the look):
    PYTHONPATH=. python tests/planner/test_render.py --regenerate-golden
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pybullet as p
import pytest

from demo.participants.scene import make_scene
from fusion.data.head_pose import head_rotation, ray_angles, ray_direction
from planner import World
from planner import clip as clip_mod
from planner import preview as pv
from robot_assets import catalog

GOLDEN = Path(__file__).parents[1] / "golden" / "preview_first_person.png"
GOLDEN_MIN_PSNR_DB = 35.0  # identical on one machine (inf); margin for other CPUs and builds
SMALL = (320, 240)


def _ik_plan(world, object_id, n=12, duration=1.5):
    """A PickPlan stand-in: joint-space line from home to an IK solution above a block."""
    pos, _ = world.object_pose(object_id)
    goal = p.calculateInverseKinematics(
        world.robot, world.grasp_link, [pos[0], pos[1], pos[2] + 0.03], p.getQuaternionFromEuler((math.pi, 0, 0)),
        maxNumIterations=200, residualThreshold=1e-5, physicsClientId=world.client)[:7]
    q = np.linspace(world.home, np.array(goal), n)
    return SimpleNamespace(waypoints=q, times=np.linspace(0.0, duration, n), ee_path=world.ee_positions(q),
                           object_id=object_id)


@pytest.fixture(scope="module")
def rows():
    return make_scene(np.random.default_rng(0), "p00")


@pytest.fixture(scope="module")
def world(rows):
    w = World(rows)
    yield w
    pv.release(w)
    w.close()


@pytest.fixture(scope="module")
def plan(world, rows):
    return _ik_plan(world, rows[6]["object_id"])


def _diff_mask(a, b, thr=12):
    return np.abs(a.astype(np.int16) - b.astype(np.int16)).max(axis=2) > thr


def _near(mask, uv, radius):
    """Number of mask pixels within ``radius`` px of ``uv``."""
    vs, us = np.nonzero(mask)
    return int(np.sum((us + 0.5 - uv[0]) ** 2 + (vs + 0.5 - uv[1]) ** 2 <= radius**2))


def _hsv(img):
    return cv2.cvtColor(img, cv2.COLOR_RGB2HSV).astype(float)


# ----------------------------------------------------------------------------- cameras

def test_camera_matrices_are_pybullets(world):
    cam = pv.first_person_camera(((-0.7, 0.1, 0.45), 0.2, 0.5, -0.3), size=SMALL)
    view = p.computeViewMatrix(cam.eye, cam.target, cam.up, physicsClientId=world.client)
    proj = p.computeProjectionMatrixFOV(cam.fov_y_deg, cam.width / cam.height, cam.near, cam.far,
                                        physicsClientId=world.client)
    mine = cam.pybullet_matrices()
    np.testing.assert_allclose(mine[0], view, atol=1e-6)
    np.testing.assert_allclose(mine[1], proj, atol=1e-6)


def test_first_person_camera_is_the_head_frame():
    xyz, roll, pitch, yaw = (-0.7, 0.05, 0.4), 0.3, 0.45, 0.25
    cam = pv.first_person_camera((xyz, roll, pitch, yaw), size=(640, 480))
    facing = np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), -math.sin(pitch)])
    r = head_rotation(roll, pitch, yaw)
    np.testing.assert_allclose(r[:, 0], facing, atol=1e-12)  # the spec's facing ray
    np.testing.assert_allclose(ray_direction(pitch, yaw), facing, atol=1e-15)
    np.testing.assert_allclose(ray_angles(2.5 * facing), (pitch, yaw), atol=1e-12)
    q = p.getQuaternionFromEuler((roll, pitch, yaw))  # intrinsic z-y-x == PyBullet's Euler
    np.testing.assert_allclose(np.array(p.getMatrixFromQuaternion(q)).reshape(3, 3), r, atol=1e-12)
    # Horizontal field of view 60 deg: focal length from the image width.
    assert cam.focal_px == pytest.approx(320.0 / math.tan(math.radians(30.0)), rel=1e-9)
    # Pinhole projection in closed form: d ahead, a to the head's left, b up.
    d, a, b = 0.8, 0.07, -0.05
    pt = np.array(xyz) + d * r[:, 0] + a * r[:, 1] + b * r[:, 2]
    uv = pv.project(cam, pt)[0]
    f = cam.focal_px
    np.testing.assert_allclose(uv, [320.0 - f * a / d, 240.0 - f * b / d], atol=1e-6)
    assert np.all(np.isnan(pv.project(cam, np.array(xyz) - 0.5 * r[:, 0])))  # behind the eye


def _component_centroid(mask, uv):
    n, labels = cv2.connectedComponents(mask.astype(np.uint8))
    lab = labels[int(uv[1]), int(uv[0])]
    if lab == 0:
        return None
    vs, us = np.nonzero(labels == lab)
    return np.array([us.mean() + 0.5, vs.mean() + 0.5])


def _colour_mask(img, colour):
    r, g, b = (np.array(catalog.RGBA[colour][:3]) * 255).astype(np.uint8)
    hue = _hsv(np.array([[[r, g, b]]], np.uint8))[0, 0, 0]
    hsv = _hsv(img)
    dh = np.abs(hsv[..., 0] - hue)
    dh = np.minimum(dh, 180 - dh)
    return (dh < 6) & (hsv[..., 1] > 120) & (hsv[..., 2] > 40)


def test_block_on_the_facing_ray_lands_at_the_image_centre(world, rows):
    # A block whose same-coloured twins are well apart from it, seen from the nominal head.
    head = np.array(catalog.PARTICIPANT_HEAD)
    for row in rows:
        same = [r for r in rows if r["colour"] == row["colour"] and r is not row]
        d0 = np.array([row["x"], row["y"], row["z"]]) - head
        angles = [math.degrees(math.acos(np.dot(d0, d1) / np.linalg.norm(d0) / np.linalg.norm(d1)))
                  for d1 in (np.array([r["x"], r["y"], r["z"]]) - head for r in same)]
        if min(angles) > 9.0:
            break
    else:  # pragma: no cover - the fixed scene has one
        pytest.fail("no isolated block in the scene")
    centre = np.array([row["x"], row["y"], row["z"]])
    _, _, pitch, yaw = pv.nominal_head_pose(centre)
    w, h = SMALL
    for roll in (0.0, 0.35):
        img = pv.render_preview(world, guess_id=None, target_id=None, head_pose=(head, roll, pitch, yaw),
                                size=SMALL, show_overlays=False)
        mask = _colour_mask(img, row["colour"])
        c = _component_centroid(mask, (w / 2, h / 2))
        assert c is not None, f"centre pixel is not the {row['colour']} block"
        assert np.hypot(*(c - [w / 2, h / 2])) < 4.0
    # Turning the head left by 8 deg moves the block right by f tan(8 deg).
    delta = math.radians(8.0)
    img = pv.render_preview(world, guess_id=None, target_id=None, head_pose=(head, 0.0, pitch, yaw + delta),
                            size=SMALL, show_overlays=False)
    cam = pv.make_camera("first_person", head_pose=(head, 0.0, pitch, yaw + delta), size=SMALL)
    expect_du = cam.focal_px * math.tan(delta)
    mask = _colour_mask(img, row["colour"])
    c = _component_centroid(mask, (w / 2 + expect_du, h / 2))
    assert c is not None
    assert c[0] - w / 2 == pytest.approx(expect_du, abs=4.0)


# ----------------------------------------------------------------------------- markers

def test_white_cylinder_marks_the_guess(world, rows):
    base = pv.render_preview(world, guess_id=None, target_id=None, camera="overview", size=SMALL,
                             show_overlays=False)
    cam = pv.overview_camera(SMALL)
    seen = []
    for row in (rows[2], rows[11]):
        oid = row["object_id"]
        img = pv.render_preview(world, guess_id=oid, target_id=None, camera="overview", size=SMALL,
                                show_overlays=False)
        mask = _diff_mask(img, base)
        assert mask.sum() > 30
        geo = catalog.geometry(row["shape"], row["size"])
        height = geo.height + catalog.STUD_HEIGHT + pv.CYLINDER_EXTRA_HEIGHT
        uv = pv.project(cam, [row["x"], row["y"], 0.5 * height])[0]
        vs, us = np.nonzero(mask)
        assert np.hypot(us.mean() + 0.5 - uv[0], vs.mean() + 0.5 - uv[1]) < 5.0
        # Every changed pixel lies within the projected bounding box of the cylinder.
        rad = geo.footprint_radius + pv.CYLINDER_GAP
        corners = np.array([[row["x"] + sx * rad, row["y"] + sy * rad, z]
                            for sx in (-1, 1) for sy in (-1, 1) for z in (0.0, height)])
        box = pv.project(cam, corners)
        assert us.min() + 0.5 >= box[:, 0].min() - 2 and us.max() + 0.5 <= box[:, 0].max() + 2
        assert vs.min() + 0.5 >= box[:, 1].min() - 2 and vs.max() + 0.5 <= box[:, 1].max() + 2
        # ... and it is whiter there: less saturated, and its darkest channel is lifted.
        assert _hsv(img)[mask][:, 1].mean() < _hsv(base)[mask][:, 1].mean() - 20
        assert img[mask].min(axis=1).mean() > base[mask].min(axis=1).astype(float).mean() + 30
        seen.append(uv)
    assert np.hypot(*(seen[0] - seen[1])) > 20  # two guesses, two places


def test_orange_ring_surrounds_the_target(world, rows):
    row = rows[9]
    oid = row["object_id"]
    # Straight down from 0.8 m: the ring is a circle around the block's projection.
    cam = pv.Camera(eye=(row["x"], row["y"], 0.8), target=(row["x"], row["y"], 0.0), up=(1.0, 0.0, 0.0),
                    fov_y_deg=30.0, width=240, height=240)
    base = pv.render_preview(world, guess_id=None, target_id=None, camera=cam, show_overlays=False)
    img = pv.render_preview(world, guess_id=None, target_id=oid, camera=cam, show_overlays=False)
    mask = _diff_mask(img, base)
    vs, us = np.nonzero(mask)
    uv = pv.project(cam, [row["x"], row["y"], 0.0])[0]
    assert np.hypot(us.mean() + 0.5 - uv[0], vs.mean() + 0.5 - uv[1]) < 2.0
    r_mid = catalog.geometry(row["shape"], row["size"]).footprint_radius + pv.RING_GAP + 0.5 * pv.RING_WIDTH
    dist = np.hypot(us + 0.5 - uv[0], vs + 0.5 - uv[1])
    assert np.median(dist) == pytest.approx(cam.focal_px * r_mid / (0.8 - pv.RING_LIFT), rel=0.1)
    hue = _hsv(img)[mask][:, 0]
    assert np.mean((hue > 8) & (hue < 20)) > 0.9  # orange (OpenCV hue 0-180)
    # From the participant's head the ring is still around the target's projection.
    head = pv.nominal_head_pose((0.0, 0.0, 0.0))
    a = pv.render_preview(world, guess_id=None, target_id=None, head_pose=head, size=SMALL, show_overlays=False)
    b = pv.render_preview(world, guess_id=None, target_id=oid, head_pose=head, size=SMALL, show_overlays=False)
    mask = _diff_mask(a, b)
    vs, us = np.nonzero(mask)
    uv = pv.project(pv.make_camera("first_person", head_pose=head, size=SMALL), [row["x"], row["y"], 0.0])[0]
    assert us.min() < uv[0] < us.max() and vs.min() < uv[1] < vs.max()
    assert np.hypot(us.mean() + 0.5 - uv[0], vs.mean() + 0.5 - uv[1]) < 6.0


# ----------------------------------------------------------------------------- the plan

def test_ghost_arms_stand_along_the_end_effector_path(world, plan):
    cam = pv.overview_camera(SMALL)
    kw = dict(guess_id=None, target_id=None, plan=plan, camera="overview", size=SMALL, show_overlays=False,
              show_path=False)
    none = pv.render_preview(world, n_ghosts=0, **kw)
    ghosts = pv.render_preview(world, n_ghosts=4, **kw)
    mask = _diff_mask(ghosts, none)
    # Where the ghosts' hands are, by the world's own forward kinematics.
    q = pv.configurations_along(plan, pv.path_fractions(4))
    hands = pv.project(cam, world.ee_positions(q))
    for uv in hands:
        assert _near(mask, uv, 6) > 5, f"no ghost pixels near the hand at {uv}"
    # The ghosts are tinted like the hologram (blue-cyan): B > R where they are.
    assert np.mean(ghosts[mask][:, 2].astype(int) - ghosts[mask][:, 0]) > 10
    # Nothing changes far from the arm (the participant's side of the table).
    far = pv.project(cam, [-0.45, 0.0, 0.0])[0]
    assert _near(mask, far, 25) == 0
    # With the ghosts at the start of the path only, the goal's hand shows nothing.
    start_only = SimpleNamespace(waypoints=plan.waypoints[:1], times=plan.times[:1], ee_path=plan.ee_path[:1])
    img = pv.render_preview(world, n_ghosts=4, **{**kw, "plan": start_only})
    assert _near(_diff_mask(img, none), hands[-1], 6) == 0


def test_end_effector_path_is_drawn_along_its_projection(world, plan):
    cam = pv.overview_camera(SMALL)
    kw = dict(guess_id=None, target_id=None, plan=plan, camera="overview", size=SMALL, show_overlays=False,
              n_ghosts=0)
    line = pv.render_preview(world, show_path=True, **kw)
    mask = _diff_mask(line, pv.render_preview(world, show_path=False, **kw))
    uv = pv.project(cam, plan.ee_path)
    dense = np.concatenate([np.linspace(a, b, 10, endpoint=False) for a, b in zip(uv[:-1], uv[1:])])
    vs, us = np.nonzero(mask)
    d = np.min(np.hypot(us[:, None] + 0.5 - dense[None, :, 0], vs[:, None] + 0.5 - dense[None, :, 1]), axis=1)
    assert np.mean(d < 3.5) > 0.97  # the changed pixels hug the projected path (line + antialiasing)
    covered = [_near(mask, q, 2.0) > 0 for q in dense[::3]]
    assert np.mean(covered) > 0.95  # and the path is drawn all along


def test_rendering_leaves_the_world_as_it_was(world, plan, rows):
    world.set_arm(world.home)
    q0 = world.arm_configuration()
    poses = {r["object_id"]: world.object_pose(r["object_id"])[0] for r in rows}
    pv.render_preview(world, guess_id=rows[6]["object_id"], target_id=rows[3]["object_id"], plan=plan,
                      size=(64, 48), camera="overview", head_pose=pv.nominal_head_pose())
    np.testing.assert_array_equal(world.arm_configuration(), q0)
    for oid, pos in poses.items():
        np.testing.assert_array_equal(world.object_pose(oid)[0], pos)


def _hand_positions(world, qs):
    """World positions of the Panda's hand body (wider than the grasp point between the fingertips)."""
    keep = world.arm_configuration()
    link = world.link_index["panda_hand"]
    out = []
    try:
        for q in qs:
            world.set_arm(q)
            out.append(p.getLinkState(world.robot, link, computeForwardKinematics=True,
                                      physicsClientId=world.client)[4])
    finally:
        world.set_arm(keep)
    return np.array(out)


def test_clip_frames_move_along_the_trajectory(world, plan, tmp_path):
    n = 10
    path = clip_mod.render_clip(world, plan, tmp_path / "pick.mp4", frames=n, camera="overview", size=SMALL,
                                guess_id=None)
    assert path.suffix == ".mp4" and path.is_file()
    frames = clip_mod.read_clip(path)
    assert len(frames) == n and frames[0].shape == (SMALL[1], SMALL[0], 3)
    # The hand at each frame's time, interpolated here and by the world's forward kinematics.
    t = np.linspace(plan.times[0], plan.times[-1], n)
    q = np.stack([np.interp(t, plan.times, plan.waypoints[:, j]) for j in range(7)], axis=1)
    cam = pv.overview_camera(SMALL)
    hands = pv.project(cam, _hand_positions(world, q))
    grey = [cv2.GaussianBlur(cv2.cvtColor(f, cv2.COLOR_RGB2GRAY), (3, 3), 0).astype(int) for f in frames]
    moving = [i for i in range(1, n) if np.hypot(*(hands[i] - hands[0])) > 30]
    assert len(moving) >= 3
    # Pixels change where the hand went (unless it passed in front of the white arm's own start pose).
    hits = [_near(np.abs(grey[i] - grey[0]) > 40, hands[i], 8) > 3 for i in moving]
    assert np.mean(hits) >= 0.6, hits
    early = np.abs(grey[1] - grey[0]) > 40
    assert np.hypot(*(hands[-1] - hands[1])) > 30 and _near(early, hands[-1], 8) == 0  # not there yet
    # Each frame is the arm at its own time: it matches a still of the world's arm there best.
    keep = world.arm_configuration()
    stills = []
    try:
        for qi in q:
            world.set_arm(qi)
            stills.append(pv.render_preview(world, guess_id=None, target_id=None, camera="overview", size=SMALL,
                                            show_overlays=False))
    finally:
        world.set_arm(keep)
    for i in (0, 3, 6, 9):
        scores = [pv.psnr(frames[i], still) for still in stills]
        assert int(np.argmax(scores)) == i, scores
    # A GIF is written (and read back) when asked for.
    gif = clip_mod.write_clip(frames[:3], tmp_path / "pick.gif")
    assert gif.suffix == ".gif" and len(clip_mod.read_clip(gif)) == 3


# ----------------------------------------------------------------------------- errors, golden

def test_bad_arguments_are_named(world):
    with pytest.raises(KeyError, match="nope"):
        pv.render_preview(world, guess_id="nope", target_id=None, size=(32, 24))
    with pytest.raises(ValueError, match="camera"):
        pv.render_preview(world, guess_id=None, target_id=None, camera="ceiling", size=(32, 24))
    with pytest.raises(ValueError, match="renderer"):
        pv.render_preview(world, guess_id=None, target_id=None, renderer="vulkan", size=(32, 24))
    with pytest.raises(ValueError, match="NaN"):
        pv.render_preview(world, guess_id=None, target_id=None, head_pose=((np.nan, 0, 0.4), 0, 0, 0))
    with pytest.raises(ValueError, match="waypoints"):
        pv.render_preview(world, guess_id=None, target_id=None, size=(32, 24),
                          plan=SimpleNamespace(waypoints=np.zeros((3, 6)), times=np.zeros(3)))
    with pytest.raises(ValueError, match="project"):
        pv.project(object(), [0, 0, 0])


def golden_image(world, rows, plan) -> np.ndarray:
    beliefs = {r["object_id"]: 0.01 for r in rows}
    beliefs.update({rows[6]["object_id"]: 0.62, rows[7]["object_id"]: 0.21, rows[3]["object_id"]: 0.07})
    return pv.render_preview(world, guess_id=rows[6]["object_id"], target_id=rows[3]["object_id"], plan=plan,
                             beliefs=beliefs, speech_text="please give me the small green one",
                             head_pose=pv.nominal_head_pose((0.0, 0.0, 0.0)), size=SMALL)


def test_golden_image(world, rows, plan):
    img = golden_image(world, rows, plan)
    golden = pv.load_png(GOLDEN)
    assert pv.psnr(img, golden) >= GOLDEN_MIN_PSNR_DB, (
        "preview differs from tests/golden; if intended: PYTHONPATH=. python tests/planner/test_render.py --regenerate-golden")
    # The tolerance is tight enough to notice a missing marker.
    no_guess = pv.render_preview(world, guess_id=None, target_id=rows[3]["object_id"], plan=plan,
                                 head_pose=pv.nominal_head_pose((0.0, 0.0, 0.0)), size=SMALL)
    assert pv.psnr(no_guess, golden) < GOLDEN_MIN_PSNR_DB


def _regenerate_golden() -> None:
    rows = make_scene(np.random.default_rng(0), "p00")
    with World(rows) as world:
        img = golden_image(world, rows, _ik_plan(world, rows[6]["object_id"]))
        pv.release(world)
    print(pv.save_png(GOLDEN, img))


if __name__ == "__main__":
    if sys.argv[1:] == ["--regenerate-golden"]:
        _regenerate_golden()
    else:
        print(__doc__)


_EGL_SCRIPT = """
import numpy as np
from demo.participants.scene import make_scene
from planner import World, preview as pv
rows = make_scene(np.random.default_rng(0), "p00")
with World(rows) as w:
    try:
        egl = pv.render_preview(w, guess_id="o01", target_id="o00", camera="overview", size=(160, 120),
                                renderer="egl", show_overlays=False)
    except RuntimeError as exc:
        print("NO-EGL", exc)
        raise SystemExit(0)
    tiny = pv.render_preview(w, guess_id="o01", target_id="o00", camera="overview", size=(160, 120),
                             show_overlays=False)
    print("PSNR", pv.psnr(egl, tiny))
"""


@pytest.mark.skipif(os.environ.get("MRFETCH_TEST_EGL") != "1", reason="set MRFETCH_TEST_EGL=1 to try the EGL plugin")
def test_egl_renderer_draws_the_same_scene():
    # In a subprocess: a broken EGL driver can crash the interpreter.
    res = subprocess.run([sys.executable, "-c", _EGL_SCRIPT], capture_output=True, text=True, timeout=120,
                         cwd=Path(__file__).parents[2], env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[2])})
    assert res.returncode == 0, res.stderr[-2000:]
    if "NO-EGL" in res.stdout:
        pytest.skip(res.stdout.strip().splitlines()[-1])
    psnr = float(res.stdout.split("PSNR")[-1].split()[0])
    assert psnr > 20.0  # same geometry, different lighting model


# ----------------------------------------------------------------------------- mrfetch render

def test_render_command_writes_the_first_wizard_decision(tmp_path, capsys):
    from demo.cli import main
    from fusion.data.reader import read_dataset
    from fusion.data.writer import write_dataset
    from demo.participants.simulation_config import SimulationConfig
    from demo.participants.simulate import simulate
    from demo.cli import render as render_cli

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
        assert len(clips) == 1 and len(clip_mod.read_clip(clips[0])) == 3
    assert main(["render", str(folder), "--participant", "nobody", "--request", "0", "--out", str(out)]) == 2
    assert "no participant 'nobody'" in capsys.readouterr().out
