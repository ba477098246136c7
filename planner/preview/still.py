"""The still preview of a decision: :func:`render_preview`."""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from fusion.config import DEFAULT_THRESHOLD
from planner.preview.camera import DEFAULT_SIZE, is_first_person, make_camera
from planner.preview.compose import Content, compose, scene_image, virtual_layer
from fusion.config import check_threshold
from planner.preview.plan_sampling import configurations_along, path_fractions, plan_arrays, plan_ee_path
from planner.preview.stage import PreviewStage
from planner.preview.style import DEFAULT_STYLE, Style


def request_content(stage: PreviewStage, camera, *, guess_id, target_id, beliefs, speech_text, head_pose,
                    threshold, style) -> Content:
    """The checked :class:`Content` of a render (a KeyError names an unknown object id)."""
    for oid in (guess_id, target_id):
        if oid not in (None, ""):
            stage.world.body_of(oid)
    return Content(guess_id, target_id, beliefs, speech_text, head_pose,
                   show_head=head_pose is not None and not is_first_person(camera),
                   threshold=check_threshold(threshold), style=style)


def render_preview(stage: PreviewStage, *, guess_id: str | None, target_id: str | None, plan=None,
                   beliefs: Mapping[str, float] | None = None, speech_text: str = "", head_pose=None,
                   camera="first_person", size: Sequence[int] = DEFAULT_SIZE, n_ghosts: int = 4,
                   threshold: float = DEFAULT_THRESHOLD, style: Style = DEFAULT_STYLE, show_path: bool = True,
                   show_overlays: bool = True) -> np.ndarray:
    """The mixed-reality preview of a decision as an RGB image ``(H, W, 3) uint8``.

    stage : the :class:`PreviewStage` of the world to draw.
    guess_id / target_id : objects to mark with the white cylinder / orange ring (None: no marker).
    plan : a planned pick (``waypoints (K, 7)``, ``times (K,)``, optionally ``ee_path (K, 3)``);
        drawn as ``n_ghosts`` ghost arms along the path and the end-effector path as a line.
    beliefs : object id -> probability; the top ``style.n_bars`` are drawn as bars.
    speech_text : the current speech hypothesis.
    head_pose : ``(xyz, roll, pitch, yaw)`` of the participant's head (dataset convention);
        the first-person camera's pose, and drawn in the overview.
    camera : "first_person", "overview" or a :class:`Camera`.
    threshold : the decision threshold the guess was made with, marked on the belief bars.

    The world is not changed: its arm and blocks stay where they were.
    """
    if n_ghosts < 0:
        raise ValueError(f"n_ghosts must be >= 0, got {n_ghosts}")
    content = request_content(stage, camera, guess_id=guess_id, target_id=target_id, beliefs=beliefs,
                              speech_text=speech_text, head_pose=head_pose, threshold=threshold, style=style)
    cam = make_camera(camera, head_pose=head_pose, size=size)
    q = plan_arrays(plan)[0] if plan is not None else None
    stage.sync()
    img, depth = scene_image(stage, cam)
    ee, ghosts = None, ()
    if plan is not None:
        ee = plan_ee_path(plan, q, stage.holograms.ee_positions)
        ghosts = configurations_along(plan, path_fractions(n_ghosts), ee)
    layer = virtual_layer(stage, cam, content, ghosts)
    return compose(img, depth, cam, stage.world, content, layer, ee_path=ee if show_path else None,
                   has_plan=plan is not None, show_overlays=show_overlays)
