"""A short clip of the arm moving along a planned pick, as the preview shows it.

Frames are rendered like :func:`planner.preview.render_preview` (same cameras,
markers and overlays) with the preview's mirror of the arm set to the plan's
configuration at evenly spaced times; the world itself is never moved.  Only the arm
moves during a clip: the room, table and blocks are rendered once, and each
frame renders the arm alone in its screen rectangle and merges it by depth; the
virtual markers are likewise rendered once and composited into every frame
against that frame's depth.

Written as MP4 (OpenCV's ``mp4v`` codec) when the path ends in ``.mp4`` (the
default) and OpenCV can write it; otherwise, or when the path ends in ``.gif``,
as a GIF through Pillow.  Both read back with ``cv2.VideoCapture``.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np

from fusion.data.head_pose import check_head_pose
from planner import preview as pv

DEFAULT_FPS = 15.0


def clip_frames(world, plan, *, frames: int = 30, camera="overview", head_pose=None,
                size: Sequence[int] = pv.DEFAULT_SIZE, guess_id: str | None = None, target_id: str | None = None,
                beliefs: Mapping[str, float] | None = None, speech_text: str = "", renderer: str = "tiny",
                style: pv.Style = pv.DEFAULT_STYLE):
    """Yields ``(t, image)`` for ``frames`` evenly spaced times from the plan's first to last time."""
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    q, times = pv.plan_arrays(plan)
    for name, oid in (("guess_id", guess_id), ("target_id", target_id)):
        if oid not in (None, ""):
            world.body_of(oid)
    cam = pv.make_camera(camera, head_pose=head_pose, size=size)
    stage = pv.stage_of(world, renderer)
    world._preview_cache["last_camera"] = cam
    ee = pv.plan_ee_path(stage, plan, q)
    stage.park_all()
    pv.place_markers(stage, world, guess_id, target_id, style)
    hit = None
    if head_pose is not None and not pv.is_first_person(camera):
        hit = pv.place_head(stage, head_pose, style)
    layer = pv.virtual_layer(stage, cam)
    t_frames = np.linspace(times[0], times[-1], frames)
    q_frames = pv.configurations_at(plan, t_frames)
    try:
        # Only the arm moves: render room, table and blocks once, then per frame the
        # arm alone in its screen rectangle, merged by depth.
        stage.show_only(robot=False, blocks=True)
        still, still_depth = pv.scene_image(stage, cam)
        stage.show_only(robot=True, blocks=False)
        for t, qt in zip(t_frames, q_frames):
            stage.set_robot(qt)
            img, depth = still.copy(), still_depth.copy()
            window = stage.robot_window(cam)
            if window is not None:
                u0, v0, u1, v1 = window
                rgb, d, seg = stage.capture(stage.scene, cam, window)
                arm = (seg >= 0) & (d < depth[v0:v1, u0:u1])
                img[v0:v1, u0:u1][arm] = rgb[arm]
                depth[v0:v1, u0:u1][arm] = d[arm]
            pv.blend_layer(img, depth, layer)
            if hit is not None:
                pv.draw_polyline(img, cam, np.array([check_head_pose(head_pose)[0], hit]), style.head_ray_rgb, 1)
            if head_pose is not None and not pv.is_first_person(camera):
                pv.draw_head_outline(img, cam, head_pose, style)
            pv.draw_polyline(img, cam, ee, style.path_rgb, style.path_thickness)
            pv.draw_marker_outlines(img, cam, world, guess_id, target_id, style)
            pv.draw_overlays(img, world, cam, guess_id=guess_id, target_id=target_id, beliefs=beliefs,
                             speech_text=speech_text, has_plan=False, style=style,
                             caption=f"t = {t - times[0]:.2f} s of {times[-1] - times[0]:.2f} s")
            yield float(t), img
    finally:
        stage.show_only(robot=True, blocks=True)
        stage.sync(world)  # the mirror follows the world again


def _write_mp4(path: Path, images: list[np.ndarray], fps: float) -> bool:
    h, w = images[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
    if not writer.isOpened():
        return False
    try:
        for img in images:
            writer.write(cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    finally:
        writer.release()
    return path.is_file() and path.stat().st_size > 0


def _write_gif(path: Path, images: list[np.ndarray], fps: float) -> None:
    from PIL import Image  # Pillow comes with matplotlib

    frames = [Image.fromarray(img) for img in images]
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(round(1000.0 / fps)), loop=0)


def write_clip(images: Sequence[np.ndarray], path, fps: float = DEFAULT_FPS) -> Path:
    """Writes RGB frames to ``path`` (.mp4, falling back to .gif beside it; or .gif); returns the file written."""
    images = list(images)
    if not images:
        raise ValueError("write_clip: no frames")
    if fps <= 0:
        raise ValueError(f"write_clip: fps must be > 0, got {fps}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() != ".gif":
        if _write_mp4(path, images, fps):
            return path
        path.unlink(missing_ok=True)
        path = path.with_suffix(".gif")
    _write_gif(path, images, fps)
    return path


def render_clip(world, plan, path, *, frames: int = 30, fps: float = DEFAULT_FPS, camera="overview",
                head_pose=None, size: Sequence[int] = pv.DEFAULT_SIZE, guess_id: str | None = None,
                target_id: str | None = None, beliefs: Mapping[str, float] | None = None, speech_text: str = "",
                renderer: str = "tiny", style: pv.Style = pv.DEFAULT_STYLE) -> Path:
    """Renders ``frames`` frames of the arm along ``plan`` and writes them to ``path``
    (see :func:`write_clip`); returns the file written (``.gif`` if MP4 was not possible).
    Markers and overlays as in :func:`planner.preview.render_preview`.
    """
    images = [img for _, img in clip_frames(world, plan, frames=frames, camera=camera, head_pose=head_pose,
                                            size=size, guess_id=guess_id, target_id=target_id, beliefs=beliefs,
                                            speech_text=speech_text, renderer=renderer, style=style)]
    return write_clip(images, path, fps)


def read_clip(path) -> list[np.ndarray]:
    """The RGB frames of a clip, read back with ``cv2.VideoCapture``."""
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise OSError(f"read_clip: cannot open {path}")
    out = []
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            out.append(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
    finally:
        cap.release()
    return out
