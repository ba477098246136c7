"""A short clip of the arm moving along a planned pick, as the preview shows it.

Frames are composited like :func:`planner.preview.render_preview` (same cameras,
markers, overlays and the same compositing, compose.py) with the stage's mirror
of the arm set to the plan's configuration at evenly spaced times; the world
itself is never moved.  Only the arm moves during a clip: the room, table and
blocks are rendered once, and each frame renders the arm alone in its screen
rectangle and merges it by depth; the holograms are likewise rendered once and
composited into every frame against that frame's depth.

Written as MP4 (OpenCV's ``mp4v`` codec) when the path ends in ``.mp4`` (the
default) and OpenCV can write it; otherwise, or when the path ends in ``.gif``,
as a GIF through Pillow.  Both read back with ``cv2.VideoCapture``.
"""
from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np

from fusion.config import DEFAULT_THRESHOLD
from fusion.data import atomic
from planner.preview.camera import DEFAULT_SIZE, make_camera
from planner.preview.compose import compose, scene_image, virtual_layer
from planner.preview.plan_sampling import configurations_at, plan_arrays, plan_ee_path
from planner.preview.stage import PreviewStage
from planner.preview.still import request_content
from planner.preview.style import DEFAULT_STYLE, Style

DEFAULT_FPS = 15.0


def clip_frames(stage: PreviewStage, plan, *, frames: int = 30, camera="overview", head_pose=None,
                size: Sequence[int] = DEFAULT_SIZE, guess_id: str | None = None, target_id: str | None = None,
                beliefs: Mapping[str, float] | None = None, speech_text: str = "",
                threshold: float = DEFAULT_THRESHOLD, style: Style = DEFAULT_STYLE):
    """Yields ``(t, image)`` for ``frames`` evenly spaced times from the plan's first to last time."""
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    q, times = plan_arrays(plan)
    content = request_content(stage, camera, guess_id=guess_id, target_id=target_id, beliefs=beliefs,
                              speech_text=speech_text, head_pose=head_pose, threshold=threshold, style=style)
    cam = make_camera(camera, head_pose=head_pose, size=size)
    stage.sync()
    ee = plan_ee_path(plan, q, stage.holograms.ee_positions)
    layer = virtual_layer(stage, cam, content)
    t_frames = np.linspace(times[0], times[-1], frames)
    q_frames = configurations_at(plan, t_frames)
    mirror = stage.mirror
    try:
        mirror.show_only(robot=False, blocks=True)
        still, still_depth = scene_image(stage, cam)
        mirror.show_only(robot=True, blocks=False)
        for t, qt in zip(t_frames, q_frames):
            mirror.set_robot(qt)
            img, depth = still.copy(), still_depth.copy()
            window = mirror.robot_window(cam)
            if window is not None:
                u0, v0, u1, v1 = window
                rgb, d, seg = mirror.capture(cam, window)
                arm = (seg >= 0) & (d < depth[v0:v1, u0:u1])
                img[v0:v1, u0:u1][arm] = rgb[arm]
                depth[v0:v1, u0:u1][arm] = d[arm]
            compose(img, depth, cam, stage.world, content, layer, ee_path=ee, has_plan=False,
                    caption=f"t = {t - times[0]:.2f} s of {times[-1] - times[0]:.2f} s")
            yield float(t), img
    finally:
        mirror.show_only(robot=True, blocks=True)
        stage.sync()  # the mirror follows the world again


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
    # Deferred on purpose: Pillow (it comes with matplotlib, an optional dependency) is only
    # the fallback for when OpenCV cannot write MP4.
    from PIL import Image

    frames = [Image.fromarray(img) for img in images]
    frames[0].save(path, format="GIF", save_all=True, append_images=frames[1:],
                   duration=int(round(1000.0 / fps)), loop=0)


def write_clip(images: Sequence[np.ndarray], path, fps: float = DEFAULT_FPS) -> Path:
    """Writes RGB frames to ``path`` (.mp4, falling back to .gif beside it; or .gif); returns
    the file written.  Written beside, then renamed, so a reader never sees half a clip."""
    images = list(images)
    if not images:
        raise ValueError("write_clip: no frames")
    if fps <= 0:
        raise ValueError(f"write_clip: fps must be > 0, got {fps}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() != ".gif":
        tmp = atomic.temporary_sibling(path)  # it keeps the suffix, which OpenCV needs
        try:
            if _write_mp4(tmp, images, fps):
                os.replace(tmp, path)
                return path
        finally:
            tmp.unlink(missing_ok=True)
        path = path.with_suffix(".gif")
    with atomic.replacing(path) as tmp:
        _write_gif(tmp, images, fps)
    return path


def render_clip(stage: PreviewStage, plan, path, *, frames: int = 30, fps: float = DEFAULT_FPS, **kwargs) -> Path:
    """Renders ``frames`` frames of the arm along ``plan`` (the other keyword arguments as
    :func:`clip_frames`) and writes them to ``path`` (see :func:`write_clip`); returns the
    file written (``.gif`` if MP4 was not possible)."""
    images = [img for _, img in clip_frames(stage, plan, frames=frames, **kwargs)]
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
