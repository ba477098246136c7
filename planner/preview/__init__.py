"""The mixed-reality preview, off-screen: what the participant's headset showed.

The study's headset ringed the block to request in orange, marked the robot's
guess with a white cylinder and let a virtual robot play the picking motion
before the participant confirmed (paper, Figs. 3 and 4).  Usage::

    with PreviewStage(world) as stage:          # the preview's own PyBullet clients
        img = render_preview(stage, guess_id=..., target_id=..., plan=plan, threshold=0.85)
        save_png("preview.png", img)
        render_clip(stage, plan, "pick.mp4")

Modules: camera (cameras, projection), renderer (TinyRenderer / EGL),
generated_assets (files PyBullet loads), mirror and holograms (the two render
clients), stage (PreviewStage, which owns them), backdrop (room and table drawn
with numpy), markers, lines, overlay (heads-up display), plan_sampling,
compose (the one compositing path), still (render_preview), clip, image_io,
compare (checks against reference images, for CI: docs/ci.md).
See docs/rendering.md.
"""
from planner.preview.camera import (
    CAMERAS,
    DEFAULT_SIZE,
    Camera,
    first_person_camera,
    make_camera,
    nominal_head_pose,
    overview_camera,
    project,
)
from planner.preview.clip import clip_frames, read_clip, render_clip, write_clip
from planner.preview.compare import (
    ImageComparison,
    MarkerCheck,
    check_markers,
    compare_images,
    diff_image,
    marker_exclusions,
)
from planner.preview.image_io import load_png, save_png
from planner.preview.plan_sampling import configurations_along, configurations_at, path_fractions
from planner.preview.renderer import RENDERERS, resolve_renderer
from planner.preview.stage import PreviewStage
from planner.preview.still import render_preview
from planner.preview.style import DEFAULT_STYLE, Style

__all__ = [
    "CAMERAS", "DEFAULT_SIZE", "DEFAULT_STYLE", "RENDERERS", "Camera", "ImageComparison", "MarkerCheck",
    "PreviewStage", "Style", "check_markers", "clip_frames", "compare_images", "configurations_along",
    "configurations_at", "diff_image", "first_person_camera", "load_png", "make_camera", "marker_exclusions",
    "nominal_head_pose", "overview_camera", "path_fractions", "project", "read_clip", "render_clip",
    "render_preview", "resolve_renderer", "save_png", "write_clip",
]
