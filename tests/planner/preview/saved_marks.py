"""Which blocks a saved preview marks: the white guess cylinder and the orange target
ring, counted inside each block's projected marker region.

The ring is found by its hue in the saved image alone (orange is reserved for it);
the cylinder, being translucent white, by the pixels it whitens against a render of
the same preview without a guess.  The regions come from planner.preview.project
and the marker geometry, not from the renderer's output.
"""
from __future__ import annotations

import numpy as np

from planner import preview as pv
from planner.preview.markers import CYLINDER_GAP, RING_GAP, RING_LIFT, RING_WIDTH, guess_cylinder_height
from planner.preview.style import DEFAULT_STYLE
from tests.planner.preview.pixels import hsv

MIN_MARK_PIXELS = 10  # a marker covers at least this many pixels of its region (at 240x180 and up)


def marker_region(cam: pv.Camera, world, object_id: str, kind: str) -> tuple[int, int, int, int]:
    """Pixel box (u0, v0, u1, v1) of the projected guess cylinder ("guess") or ring ("ring") of a block."""
    pos, _ = world.object_pose(object_id)
    geo = world.geometry_of(object_id)
    if kind == "guess":
        r, zs = geo.footprint_radius + CYLINDER_GAP, (0.0, guess_cylinder_height(geo))
    else:
        r, zs = geo.footprint_radius + RING_GAP + RING_WIDTH, (RING_LIFT,)
    a = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    pts = [[pos[0] + r * np.cos(t), pos[1] + r * np.sin(t), z] for t in a for z in zs]
    uv = pv.project(cam, np.array(pts))
    u0, v0 = np.floor(np.nanmin(uv, axis=0)).astype(int) - 1
    u1, v1 = np.ceil(np.nanmax(uv, axis=0)).astype(int) + 1
    return max(0, u0), max(0, v0), min(cam.width, u1), min(cam.height, v1)


def ring_mask(img: np.ndarray, style=DEFAULT_STYLE) -> np.ndarray:
    """Pixels of the ring's orange (OpenCV hue within 4 of the style's, saturated and bright)."""
    want = hsv(np.array([[style.ring_rgb]], np.uint8))[0, 0, 0]
    h = hsv(img)
    return (np.abs(h[..., 0] - want) <= 4) & (h[..., 1] > 150) & (h[..., 2] > 150)


def whitened_mask(img: np.ndarray, without_guess: np.ndarray, lift: int = 25) -> np.ndarray:
    """Pixels whose darkest channel the guess cylinder lifted by more than ``lift``."""
    return img.min(axis=2).astype(int) - without_guess.min(axis=2).astype(int) > lift


def _count(mask: np.ndarray, box) -> int:
    u0, v0, u1, v1 = box
    return int(mask[v0:v1, u0:u1].sum())


def marks(img, without_guess, cam, world, guess_id: str, target_id: str) -> dict[str, int]:
    """Marker pixels per (marker, block): "guess@guess", "guess@target", "ring@target", "ring@guess"."""
    white, ring = whitened_mask(img, without_guess), ring_mask(img)
    return {"guess@guess": _count(white, marker_region(cam, world, guess_id, "guess")),
            "guess@target": _count(white, marker_region(cam, world, target_id, "guess")),
            "ring@target": _count(ring, marker_region(cam, world, target_id, "ring")),
            "ring@guess": _count(ring, marker_region(cam, world, guess_id, "ring"))}


def assert_marks_guess_and_target(img, without_guess, cam, world, guess_id: str, target_id: str) -> dict:
    """The white cylinder sits over the guess and the orange ring around the target, not the other way."""
    m = marks(img, without_guess, cam, world, guess_id, target_id)
    assert m["guess@guess"] >= MIN_MARK_PIXELS and m["guess@guess"] > 3 * m["guess@target"], m
    assert m["ring@target"] >= MIN_MARK_PIXELS and m["ring@target"] > 3 * m["ring@guess"], m
    return m
