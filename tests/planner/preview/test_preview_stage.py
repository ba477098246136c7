"""The preview's own resources (stage.py, generated_assets.py, renderer.py): the
world is read, never changed nor decorated; the stage frees its clients and files."""
from __future__ import annotations

import re
from types import SimpleNamespace

import numpy as np
import pybullet as p
import pytest

from planner import World
from planner import preview as pv
from planner.preview.generated_assets import annulus_obj_text


def test_rendering_leaves_the_world_as_it_was(stage, world, plan, rows):
    world.set_arm(world.home)
    q0 = world.arm_configuration()
    poses = {r["object_id"]: world.object_pose(r["object_id"])[0] for r in rows}
    attributes = dict(vars(world))
    pv.render_preview(stage, guess_id=rows[6]["object_id"], target_id=rows[3]["object_id"], plan=plan,
                      size=(64, 48), camera="overview", head_pose=pv.nominal_head_pose())
    list(pv.clip_frames(stage, plan, frames=2, size=(64, 48)))
    np.testing.assert_array_equal(world.arm_configuration(), q0)
    for oid, pos in poses.items():
        np.testing.assert_array_equal(world.object_pose(oid)[0], pos)
    assert vars(world) == attributes  # nothing attached to the World from outside


def test_the_mirror_follows_the_world(rows):
    """A block moved and a box added in the world after the stage was made show in the next render."""
    with World(rows) as world, pv.PreviewStage(world) as stage:
        kw = dict(guess_id=None, target_id=None, camera="overview", size=(160, 120), show_overlays=False)
        before = pv.render_preview(stage, **kw)
        world.add_box((0.05, 0.05, 0.05), (0.0, -0.3, 0.05))
        after = pv.render_preview(stage, **kw)
        assert np.abs(after.astype(int) - before).max(axis=2).astype(bool).sum() > 50


def test_a_stage_frees_its_clients_and_files(rows, plan):
    with World(rows) as world:
        attributes = dict(vars(world))
        stage = pv.PreviewStage(world)
        pv.render_preview(stage, guess_id=None, target_id=rows[0]["object_id"], plan=plan, size=(64, 48))
        assert vars(world) == attributes  # the stage holds the world, not the other way round
        clients = [stage.client]
        assert stage.mirror.client == stage.holograms.client == stage.client  # one client, both layers
        folder = stage.assets.folder
        assert all(p.isConnected(physicsClientId=c) for c in clients)
        assert sorted(f.suffix for f in folder.iterdir()) == [".obj", ".urdf"]  # ring and ghost Panda
        stage.close()
        stage.close()  # idempotent
        assert stage.closed and not folder.exists()
        assert not any(p.isConnected(physicsClientId=c) for c in clients)
        assert world.client not in clients and p.isConnected(physicsClientId=world.client)
        with pytest.raises(ValueError, match="PreviewStage is closed"):
            pv.render_preview(stage, guess_id=None, target_id=None, size=(64, 48))
        # Garbage collection frees them too.
        stage = pv.PreviewStage(world)
        clients, folder = [stage.client], stage.assets.folder
        del stage
        assert not folder.exists() and not any(p.isConnected(physicsClientId=c) for c in clients)
        stage = pv.PreviewStage(world)
    with pytest.raises(ValueError, match="World is closed"):
        pv.render_preview(stage, guess_id=None, target_id=None, size=(64, 48))
    with pytest.raises(ValueError, match="World is closed"):
        pv.PreviewStage(world)
    stage.close()


def test_annulus_obj_is_the_ring():
    text = annulus_obj_text(0.02, 0.03, n=12)
    v = np.array([[float(x) for x in line.split()[1:]] for line in text.splitlines() if line.startswith("v ")])
    faces = [line for line in text.splitlines() if line.startswith("f ")]
    assert v.shape == (24, 3) and len(faces) == 24 and np.all(v[:, 2] == 0.0)
    np.testing.assert_allclose(np.hypot(v[0::2, 0], v[0::2, 1]), 0.02, atol=1e-6)
    np.testing.assert_allclose(np.hypot(v[1::2, 0], v[1::2, 1]), 0.03, atol=1e-6)
    assert all(re.fullmatch(r"f (\d+)//1 (\d+)//1 (\d+)//1", f) for f in faces)


def test_bad_arguments_are_named(stage, world):
    with pytest.raises(KeyError, match="nope"):
        pv.render_preview(stage, guess_id="nope", target_id=None, size=(32, 24))
    with pytest.raises(ValueError, match="camera"):
        pv.render_preview(stage, guess_id=None, target_id=None, camera="ceiling", size=(32, 24))
    with pytest.raises(ValueError, match="renderer"):
        pv.PreviewStage(world, renderer="vulkan")
    with pytest.raises(ValueError, match="NaN"):
        pv.render_preview(stage, guess_id=None, target_id=None, head_pose=((np.nan, 0, 0.4), 0, 0, 0))
    with pytest.raises(ValueError, match="waypoints"):
        pv.render_preview(stage, guess_id=None, target_id=None, size=(32, 24),
                          plan=SimpleNamespace(waypoints=np.zeros((3, 6)), times=np.zeros(3)))
    with pytest.raises(ValueError, match="frames"):
        list(pv.clip_frames(stage, SimpleNamespace(waypoints=np.zeros((3, 7)), times=np.zeros(3)), frames=0))


def test_each_layer_is_rendered_alone_and_the_other_put_back(world, rows, plan):
    """The scene and the holograms share the stage's client: the scene's image shows no
    hologram, the holograms' image no body of the scene, and both come back where they were."""
    with pv.PreviewStage(world) as stage:
        kw = dict(guess_id=rows[6]["object_id"], target_id=rows[3]["object_id"], plan=plan, size=(160, 120),
                  camera="overview", head_pose=pv.nominal_head_pose())
        pv.render_preview(stage, **kw)  # leaves the ghosts and markers placed
        cam = pv.make_camera("overview", size=(160, 120))
        holograms, scene = set(stage.holograms.alpha_of), set(stage.mirror.bodies())
        assert len(holograms) >= 6 and not holograms & scene  # 4 ghosts, ring, cylinder, head (and disc)

        def poses():
            return np.array([np.concatenate(p.getBasePositionAndOrientation(b, physicsClientId=stage.client))
                             for b in sorted(holograms | scene)])
        before = poses()
        seen_in_scene = set(np.unique(stage.capture_scene(cam)[2])) - {-1}
        seen_in_holograms = set(np.unique(stage.capture_holograms(cam)[2])) - {-1}
        assert seen_in_scene and seen_in_scene <= scene
        assert seen_in_holograms and seen_in_holograms <= holograms
        np.testing.assert_allclose(poses(), before, rtol=0, atol=1e-15)  # the quaternions to their last bit


@pytest.mark.parametrize("camera", ["first_person", "overview"])
def test_a_later_render_of_a_stage_equals_its_first(world, rows, plan, camera):
    """A view rendered by a stage that has already rendered the other view with ghosts (bodies made
    after its first render) and a clip is the first render of a fresh stage, pixel for pixel."""
    kw = dict(guess_id=rows[6]["object_id"], target_id=rows[3]["object_id"], size=(160, 120),
              head_pose=pv.nominal_head_pose())
    other = "overview" if camera == "first_person" else "first_person"
    with pv.PreviewStage(world) as stage:
        first = pv.render_preview(stage, camera=camera, **kw)
    with pv.PreviewStage(world) as stage:
        pv.render_preview(stage, camera=other, plan=plan, **kw)
        list(pv.clip_frames(stage, plan, frames=2, camera=other, **kw))
        later = pv.render_preview(stage, camera=camera, **kw)
    np.testing.assert_array_equal(later, first)
