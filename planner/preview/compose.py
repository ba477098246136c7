"""Compositing, the one path shared by the still preview and every clip frame.

1. the scene: the mirror's render pasted over the backdrop where it has a body;
2. the holograms (markers, ghosts, head), rendered alone over the screen rectangle they can cover at ``VIRTUAL_SCALE`` resolution, scaled up
   with premultiplied alpha (no halo) and min-filtered depth, and blended with
   each body's opacity where nearer than the scene (both renders share the
   projection, so real blocks and the real arm occlude them);
3. on top, at full resolution: the head's ray and edges, the end-effector path,
   the marker outlines and the heads-up overlay.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np

from planner.preview.backdrop import backdrop
from planner.preview.camera import Camera, screen_window
from planner.preview.lines import draw_polyline
from planner.preview.markers import draw_head, draw_marker_outlines, place_ghosts, place_head, place_markers
from planner.preview.overlay import draw_overlays
from planner.preview.stage import PreviewStage
from planner.preview.style import Style

# The virtual content (semi-transparent ghosts and markers) is rendered at half
# resolution and scaled up: TinyRenderer time goes with pixels, the holograms are
# soft anyway, and the markers get crisp full-resolution outlines on top.
VIRTUAL_SCALE = 0.5


@dataclass(frozen=True)
class Content:
    """What a preview shows over the scene, the same in a still and in each frame of a clip.

    ``head_pose`` is drawn (box, ray, disc) when ``show_head``; the overview shows it,
    the first-person view, which looks from it, does not.
    """

    guess_id: str | None
    target_id: str | None
    beliefs: Mapping[str, float] | None
    speech_text: str
    head_pose: tuple | None
    show_head: bool
    threshold: float
    style: Style


@dataclass(frozen=True)
class VirtualLayer:
    """The rendered holograms at the camera's full size: colour ``(H, W, 3)`` float,
    depth buffer ``(H, W)`` and opacity ``(H, W)``, plus where the head's ray meets
    the table (None when not drawn)."""

    colour: np.ndarray | None
    depth: np.ndarray | None
    alpha: np.ndarray | None
    head_hit: np.ndarray | None = None


def scene_image(stage: PreviewStage, cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    """The mirror's render over the backdrop: RGB ``(H, W, 3) uint8`` and its depth buffer."""
    rgb, depth, seg = stage.capture_scene(cam)
    img = backdrop(stage.table_boxes, cam)
    hit = seg >= 0
    img[hit] = rgb[hit]
    return img, depth


def render_holograms(stage: PreviewStage, cam: Camera):
    """The holograms placed in the stage, rendered: (colour, depth, alpha) at the
    camera's full size, or None when none is in view."""
    holo = stage.holograms
    if not holo.alpha_of:
        return None
    # Render only the rectangle that the virtual bodies can cover (pixels cost the most).
    window = screen_window(cam, holo.extent_points(), pad=2)
    if window is None:
        return None  # all out of view
    u0, v0, u1, v1 = window
    rgb, depth, seg = stage.capture_holograms(cam, window, VIRTUAL_SCALE)
    lut = np.zeros(max(holo.alpha_of) + 2, dtype=np.float32)
    for body, a in holo.alpha_of.items():
        lut[body + 1] = a
    alpha = lut[np.clip(seg + 1, 0, len(lut) - 1)]
    pre = rgb.astype(np.float32) * alpha[..., None]  # premultiplied: no halo when scaled
    size = (u1 - u0, v1 - v0)
    if rgb.shape[:2] != (size[1], size[0]):
        pre = cv2.resize(pre, size, interpolation=cv2.INTER_LINEAR)
        alpha = cv2.resize(alpha, size, interpolation=cv2.INTER_LINEAR)
        # Nearest depth, after a min filter so the soft edge pixels keep the body's depth.
        depth = cv2.resize(cv2.erode(depth, np.ones((3, 3), np.uint8)), size, interpolation=cv2.INTER_NEAREST)
    colour = pre / np.maximum(alpha, 1e-6)[..., None]
    if size != cam.size:
        full_colour = np.zeros((cam.height, cam.width, 3), np.float32)
        full_depth = np.ones((cam.height, cam.width), np.float32)
        full_alpha = np.zeros((cam.height, cam.width), np.float32)
        full_colour[v0:v1, u0:u1], full_depth[v0:v1, u0:u1], full_alpha[v0:v1, u0:u1] = colour, depth, alpha
        colour, depth, alpha = full_colour, full_depth, full_alpha
    return colour, depth, alpha


def virtual_layer(stage: PreviewStage, cam: Camera, content: Content, ghost_configurations=()) -> VirtualLayer:
    """Places the markers, the ghosts at ``ghost_configurations`` and (when shown) the
    head in the stage's holograms client and renders them."""
    holo = stage.holograms
    holo.park_all()
    place_markers(holo, stage.world, content.guess_id, content.target_id, content.style)
    place_ghosts(holo, ghost_configurations, content.style)
    hit = place_head(holo, content.head_pose, content.style) if content.show_head else None
    rendered = render_holograms(stage, cam)
    return VirtualLayer(*(rendered or (None, None, None)), head_hit=hit)


def blend_layer(img: np.ndarray, scene_depth: np.ndarray, layer: VirtualLayer) -> None:
    """Blends the holograms over ``img`` (in place) where they are nearer than the scene."""
    if layer.alpha is None:
        return
    alpha = np.where(layer.depth < scene_depth, layer.alpha, 0.0)
    where = np.nonzero(alpha)  # blend only the covered pixels (often a small part of the image)
    a = alpha[where][:, None]
    img[where] = np.clip(img[where] * (1.0 - a) + layer.colour[where] * a + 0.5, 0, 255).astype(np.uint8)


def compose(img: np.ndarray, scene_depth: np.ndarray, cam: Camera, world, content: Content, layer: VirtualLayer, *,
            ee_path: np.ndarray | None, has_plan: bool, show_overlays: bool = True, caption: str = "") -> np.ndarray:
    """Steps 2 and 3 over a scene image (in place; returned): the holograms, the head,
    the end-effector path (None: not drawn), the outlines and the overlay."""
    style = content.style
    blend_layer(img, scene_depth, layer)
    if content.show_head:
        draw_head(img, cam, content.head_pose, layer.head_hit, style)
    if ee_path is not None:
        draw_polyline(img, cam, ee_path, style.path_rgb, style.path_thickness)
    draw_marker_outlines(img, cam, world, content.guess_id, content.target_id, style)
    if show_overlays:
        draw_overlays(img, world, guess_id=content.guess_id, target_id=content.target_id, beliefs=content.beliefs,
                      speech_text=content.speech_text, has_plan=has_plan, threshold=content.threshold, style=style,
                      caption=caption)
    return img
