"""Checks of a rendered preview against a reference image, for CI.

Two checks, independent of each other:

- **pixels**: the PSNR (``cv2.PSNR``) of the render against the reference, the
  worst region (the square window of lowest PSNR) and a diff image in which the
  changed pixels are highlighted;
- **geometry**: the centres of the target's orange ring and of the guess's
  white cylinder, found in the render by their :class:`Style` colours, against
  where those markers project (:func:`planner.preview.camera.project`) around
  the target and the guess.  It needs no reference, so a marker drawn on the
  wrong block fails even where the PSNR alone would pass.

``mrfetch render --compare/--check`` (demo/cli/render.py) prints
:func:`verdict_line` and writes :func:`diff_image`.  See docs/ci.md.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from fusion.config import DEFAULT_THRESHOLD
from fusion.data.head_pose import check_head_pose, head_rotation
from planner.preview.camera import BOX_CORNER_BITS, DEFAULT_SIZE, is_first_person, make_camera, project
from planner.preview.lines import circle_points
from planner.preview.markers import (
    CYLINDER_GAP,
    HEAD_BOX_HALF_EXTENTS,
    RING_GAP,
    RING_LIFT,
    RING_WIDTH,
    guess_cylinder_height,
)
from planner.preview.mirror import SceneMirror
from fusion.config import check_threshold
from planner.preview.overlay import draw_overlays
from planner.preview.renderer import connect, disconnect
from planner.preview.style import DEFAULT_STYLE, Style

# Same renderer, same image: 35 dB is the golden image's tolerance (identical on one
# machine; margin for other CPUs and library builds).  TinyRenderer against EGL
# measures about 24.6 dB (different lighting models): compare across renderers at 20 dB.
DEFAULT_MIN_PSNR_DB = 35.0
CROSS_RENDERER_MIN_PSNR_DB = 20.0
DIFF_LEVEL = 24  # a pixel counts as changed when a channel differs by more than this
HIGHLIGHT_RGB = (255, 0, 255)  # changed pixels in the diff image (never grey, so never the background)
WORST_REGION_RGB = (255, 255, 0)
EXPECTED_RGB = (0, 255, 0)  # where a marker should be: a circle of the allowed offset
WORST_WINDOW_FRACTION = 0.1  # the worst region's side, as a fraction of the image width
# A marker's pixels: every channel within this of the style colour.  The ring's fill is
# lit (about 0.9 of the colour) and 0.9 opaque, the outlines are the colour itself.
MARKER_COLOUR_TOLERANCE = 40
MIN_MARKER_PIXELS = 6  # fewer: no marker found
MIN_FOUND_FRACTION = 0.1  # of the marker's visible template pixels, the best fit's score: less, not found
MIN_VISIBLE_FRACTION = 0.3  # of a marker's template in the image and not excluded: less, not checked
TEMPLATE_LINE_FRACTION = 0.006  # of the image width: thickness of the template's lines
# Default allowed distance between a marker's centre found and expected, as a fraction of
# the image width (4.8 px at 320, 9.6 px at 640).  Neighbouring blocks project at least
# 11.7 px apart at 320x240 in both cameras (the simulator's scenes), so a marker on
# another block is always further off.
MAX_OFFSET_FRACTION = 0.015


@dataclass(frozen=True)
class ImageComparison:
    """A render against its reference: PSNR (dB; inf when identical), the fraction of
    changed pixels, and the worst region ``(u0, v0, u1, v1)`` with its own PSNR."""

    psnr_db: float
    changed_fraction: float
    worst_region: tuple[int, int, int, int]
    worst_psnr_db: float

    @property
    def identical(self) -> bool:
        return math.isinf(self.psnr_db)


@dataclass(frozen=True)
class MarkerCheck:
    """One marker (``"ring"`` around the target, ``"guess"`` around the guess).

    ``expected_uv``: where it should be (None: no marker expected, or out of view);
    ``found_uv``: the centre found in the image (None: not found); ``offset_px``
    between the two (NaN when either is missing); ``nearest_id``: the object that
    has the marker around it, when it is not the expected one (None: none found).
    """

    marker: str
    object_id: str | None
    expected_uv: tuple[float, float] | None
    found_uv: tuple[float, float] | None
    offset_px: float
    max_offset_px: float
    nearest_id: str | None
    ok: bool
    note: str = ""

    def describe(self) -> str:
        if self.note:
            return f"{self.marker} {self.note}"
        where = "" if self.nearest_id in (None, self.object_id) else f", on {self.nearest_id}"
        return f"{self.marker} {self.offset_px:.1f} px from {self.object_id}{where}"


# -- pixels ---------------------------------------------------------------------------
def check_same_shape(image: np.ndarray, reference: np.ndarray) -> None:
    """ValueError unless both are (H, W, 3) uint8 of the same size."""
    for name, a in (("render", image), ("reference", reference)):
        if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
            raise ValueError(f"compare: the {name} must be an (H, W, 3) uint8 RGB image, got {a.shape} {a.dtype}")
    if image.shape != reference.shape:
        raise ValueError(f"compare: the reference is {reference.shape[1]}x{reference.shape[0]} but the render is "
                         f"{image.shape[1]}x{image.shape[0]}; render at the reference's size (--size) or "
                         f"write a new reference (--update)")


def psnr(image: np.ndarray, reference: np.ndarray) -> float:
    """PSNR in dB (``cv2.PSNR``, peak 255), inf when the images are identical."""
    check_same_shape(image, reference)
    return math.inf if np.array_equal(image, reference) else float(cv2.PSNR(image, reference))


def changed_mask(image: np.ndarray, reference: np.ndarray, level: int = DIFF_LEVEL) -> np.ndarray:
    """``(H, W)`` bool: some channel differs by more than ``level``."""
    check_same_shape(image, reference)
    return np.abs(image.astype(np.int16) - reference.astype(np.int16)).max(axis=2) > level


def worst_region(image: np.ndarray, reference: np.ndarray, window: int | None = None):
    """The ``window`` x ``window`` square (default a tenth of the width, at least 8 px)
    of lowest PSNR: ``((u0, v0, u1, v1), psnr_db)``; the first one when there are ties."""
    check_same_shape(image, reference)
    h, w = image.shape[:2]
    k = window or max(8, round(WORST_WINDOW_FRACTION * w))
    k = min(k, w, h)
    err = ((image.astype(np.float64) - reference.astype(np.float64)) ** 2).mean(axis=2)
    s = cv2.integral(err)  # (h + 1, w + 1): window sums in O(1) each
    sums = s[k:, k:] - s[:-k, k:] - s[k:, :-k] + s[:-k, :-k]
    v0, u0 = np.unravel_index(int(np.argmax(sums)), sums.shape)
    mse = sums[v0, u0] / (k * k)
    db = math.inf if mse <= 0 else 10.0 * math.log10(255.0**2 / mse)
    return (int(u0), int(v0), int(u0) + k, int(v0) + k), db


def compare_images(image: np.ndarray, reference: np.ndarray, *, level: int = DIFF_LEVEL) -> ImageComparison:
    """PSNR, changed fraction and worst region of ``image`` against ``reference``."""
    region, region_db = worst_region(image, reference)
    return ImageComparison(psnr(image, reference), float(changed_mask(image, reference, level).mean()), region,
                           region_db)


def diff_image(image: np.ndarray, reference: np.ndarray, comparison: ImageComparison | None = None,
               markers=(), *, level: int = DIFF_LEVEL) -> np.ndarray:
    """The render in dim grey with the changed pixels in ``HIGHLIGHT_RGB``, the worst
    region boxed in ``WORST_REGION_RGB``, and for each failed marker check a circle
    of the allowed offset where it should be and a line to where it was found."""
    mask = changed_mask(image, reference, level)
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    out = np.repeat((40 + 0.45 * grey).astype(np.uint8)[..., None], 3, axis=2)
    out[mask] = HIGHLIGHT_RGB
    if comparison is not None and not comparison.identical:
        u0, v0, u1, v1 = comparison.worst_region
        cv2.rectangle(out, (u0, v0), (u1 - 1, v1 - 1), WORST_REGION_RGB, 1)
    for m in markers:
        if m.ok or m.expected_uv is None:
            continue
        c = tuple(round(x) for x in m.expected_uv)
        cv2.circle(out, c, max(2, round(m.max_offset_px)), EXPECTED_RGB, 1)
        if m.found_uv is not None:
            cv2.line(out, c, tuple(round(x) for x in m.found_uv), EXPECTED_RGB, 1)
    return out


# -- geometry -------------------------------------------------------------------------
def marker_centre(world, object_id: str, marker: str) -> np.ndarray:
    """The world point ``(3,)`` a marker is centred on: the ring's centre on the table,
    or the middle of the cylinder's axis."""
    pos, _ = world.object_pose(object_id)
    z = RING_LIFT if marker == "ring" else 0.5 * guess_cylinder_height(world.geometry_of(object_id))
    return np.array([pos[0], pos[1], z])


def expected_centre(camera, world, object_id: str, marker: str):
    """Where the marker around ``object_id`` is centred in the image (pixels); None when
    any of it is behind the camera or all of it is out of the image."""
    uv = project(camera, np.vstack([marker_centre(world, object_id, marker),
                                    *marker_outlines(world, object_id, marker)]))
    if not np.all(np.isfinite(uv)):
        return None
    if np.any(uv[1:].max(axis=0) < 0) or np.any(uv[1:].min(axis=0) > [camera.width, camera.height]):
        return None
    return float(uv[0, 0]), float(uv[0, 1])


def marker_outlines(world, object_id: str, marker: str) -> list[np.ndarray]:
    """World polylines ``(N, 3)`` of the marker that :mod:`markers` draws around an object:
    the ring's inner and outer circles on the table, or the cylinder's bottom and top circles."""
    pos, _ = world.object_pose(object_id)
    geo = world.geometry_of(object_id)
    if marker == "ring":
        r = geo.footprint_radius + RING_GAP
        return [circle_points(pos, r, RING_LIFT), circle_points(pos, r + RING_WIDTH, RING_LIFT)]
    r = geo.footprint_radius + CYLINDER_GAP
    return [circle_points(pos, r, 0.0), circle_points(pos, r, guess_cylinder_height(geo))]


def marker_template(camera, world, object_id: str, marker: str):
    """The pixels the marker around ``object_id`` covers, as a kernel ``(h, w)`` float32
    (1 inside), its anchor (where the marker's centre projects, in kernel pixels) and
    its origin (the image pixel of the kernel's first one).
    The ring is its annulus; the cylinder, whose fill is faint, is its outline (both
    circles and the silhouette's sides).  Lines are ``TEMPLATE_LINE_FRACTION`` of the
    image width thick, for shading and anti-aliasing."""
    uv_centre = project(camera, marker_centre(world, object_id, marker))[0]
    curves = [project(camera, c) for c in marker_outlines(world, object_id, marker)]
    t = max(1, round(TEMPLATE_LINE_FRACTION * camera.width))
    allpts = np.vstack(curves)
    origin = np.floor(allpts.min(axis=0)).astype(int) - t - 1
    size = np.ceil(allpts.max(axis=0)).astype(int) + t + 2 - origin
    kernel = np.zeros((size[1], size[0]), np.uint8)
    pix = [np.round((c - origin) * 16.0).astype(np.int32) for c in curves]  # 4 fractional bits
    if marker == "ring":
        cv2.fillPoly(kernel, [pix[1]], 1, cv2.LINE_8, shift=4)
        cv2.fillPoly(kernel, [pix[0]], 0, cv2.LINE_8, shift=4)
        cv2.polylines(kernel, [pix[1]], True, 1, t, cv2.LINE_8, shift=4)
    else:
        hull = cv2.convexHull(np.vstack(pix))
        cv2.polylines(kernel, [*pix, hull], True, 1, t, cv2.LINE_8, shift=4)
    anchor = uv_centre - 0.5 - origin  # pixel centres at +0.5
    return kernel.astype(np.float32), (round(anchor[0]), round(anchor[1])), (int(origin[0]), int(origin[1]))


def marker_mask(image: np.ndarray, rgb, tolerance: int = MARKER_COLOUR_TOLERANCE) -> np.ndarray:
    """``(H, W)`` bool: every channel within ``tolerance`` of ``rgb``."""
    return np.all(np.abs(image.astype(np.int16) - np.asarray(rgb, np.int16)) <= tolerance, axis=2)


def visible_pixels(kernel: np.ndarray, origin, exclude: np.ndarray) -> int:
    """How many of the template's pixels, placed at ``origin``, fall in the image and
    outside ``exclude`` (``(H, W)`` bool)."""
    h, w = exclude.shape
    (u0, v0), (kh, kw) = origin, kernel.shape
    a0, b0 = max(0, u0), max(0, v0)
    a1, b1 = min(w, u0 + kw), min(h, v0 + kh)
    if a1 <= a0 or b1 <= b0:
        return 0
    k = kernel[b0 - v0:b1 - v0, a0 - u0:a1 - u0]
    return int(k[~exclude[b0:b1, a0:a1]].sum())


def find_marker(mask: np.ndarray, kernel: np.ndarray, anchor, visible: float):
    """Where the marker's shape (``kernel``, centred at ``anchor``) fits the marker
    pixels of ``mask`` best: the centre ``(u, v)`` in pixels (pixel centres at +0.5;
    it may lie outside the image when the marker is partly out of view), or None when
    even the best fit scores under ``MIN_FOUND_FRACTION`` of the ``visible`` template
    pixels (or under ``MIN_MARKER_PIXELS``).

    A matched filter (the count of marker pixels under the shape at each shift) rather
    than the marker pixels' bounding box: blocks in front hide parts of the ring, the
    guess's cylinder fades the ring it stands in, and the image border or the overlay
    can cut either; the best fit of the whole shape still sits on the marker.
    """
    kh, kw = kernel.shape
    # Padded so that a centre outside the image (marker partly out of view) can be found.
    padded = cv2.copyMakeBorder(mask.astype(np.float32), kh, kh, kw, kw, cv2.BORDER_CONSTANT, value=0)
    score = cv2.filter2D(padded, cv2.CV_32F, kernel, anchor=anchor, borderType=cv2.BORDER_CONSTANT)
    best = float(score.max())
    if best < max(MIN_MARKER_PIXELS, MIN_FOUND_FRACTION * visible):
        return None
    # The centre of the best plateau (a thick template fits a thin line at a few shifts).
    top = (score >= best - 0.5).astype(np.uint8)
    _, labels = cv2.connectedComponents(top)
    v, u = np.unravel_index(int(np.argmax(score)), score.shape)
    vs, us = np.nonzero(labels == labels[v, u])
    return float(us.mean() - kw + 0.5), float(vs.mean() - kh + 0.5)


def find_around(mask: np.ndarray, camera, world, object_id: str, marker: str, exclude: np.ndarray):
    """``(expected, found, visible_fraction)`` for the marker around ``object_id``:
    where it should be centred, where its shape fits ``mask`` best (None: nowhere),
    and how much of it is in the image and outside ``exclude``."""
    expected = expected_centre(camera, world, object_id, marker)
    if expected is None:
        return None, None, 0.0
    kernel, anchor, origin = marker_template(camera, world, object_id, marker)
    visible = visible_pixels(kernel, origin, exclude)
    found = find_marker(mask, kernel, anchor, visible) if visible else None
    return expected, found, visible / max(float(kernel.sum()), 1.0)


def robot_silhouette(world, cam) -> np.ndarray:
    """``(H, W)`` bool: where the preview draws the world's Panda (its mirror, synced)."""
    client = connect("tiny")
    try:
        mirror = SceneMirror(world, client, "tiny")
        mirror.sync(world)
        return mirror.capture(cam)[2] == mirror.robot
    finally:
        disconnect([client])


def marker_exclusions(world, camera="first_person", *, guess_id, target_id, beliefs=None, speech_text: str = "",
                      head_pose=None, size=DEFAULT_SIZE, threshold: float = DEFAULT_THRESHOLD,
                      style: Style = DEFAULT_STYLE, has_plan: bool = False, show_overlays: bool = True) -> np.ndarray:
    """``(H, W)`` bool: where a render of ``world`` with these arguments (those of
    :func:`render_preview`) shows something that is no marker but may have a marker's
    colour: the heads-up overlay (its legend shows both colours, its text is white),
    the real Panda (white) and, in views from outside the head, the white head box.

    The Panda's silhouette is that of a :class:`SceneMirror` of the world, the preview's
    own copy, rendered by the TinyRenderer in a client of its own, whatever renderer drew
    the image: the same exclusion for every renderer.
    """
    cam = make_camera(camera, head_pose=head_pose, size=size)
    out = np.zeros((cam.height, cam.width), bool)
    if show_overlays:
        # Drawn over black and over white: whatever it touches differs from one of them.
        for fill in (0, 255):
            img = np.full((cam.height, cam.width, 3), fill, np.uint8)
            draw_overlays(img, world, guess_id=guess_id, target_id=target_id, beliefs=beliefs,
                          speech_text=speech_text, has_plan=has_plan, threshold=check_threshold(threshold),
                          style=style)
            out |= np.any(img != fill, axis=2)
    out |= robot_silhouette(world, cam)
    if head_pose is not None and not is_first_person(camera):
        xyz, roll, pitch, yaw = check_head_pose(head_pose)
        corners = xyz + ((BOX_CORNER_BITS * 2.0 - 1.0) * np.asarray(HEAD_BOX_HALF_EXTENTS)) @ head_rotation(
            roll, pitch, yaw).T
        uv = project(cam, corners)
        if np.all(np.isfinite(uv)):
            head = np.zeros(out.shape, np.uint8)
            cv2.fillConvexPoly(head, cv2.convexHull(np.round(uv).astype(np.int32)), 1)
            out |= cv2.dilate(head, np.ones((5, 5), np.uint8)).astype(bool)
    return out


def check_markers(image: np.ndarray, camera, world, *, guess_id, target_id, exclude: np.ndarray | None = None,
                  style: Style = DEFAULT_STYLE, max_offset_px: float | None = None) -> tuple[MarkerCheck, ...]:
    """The ring's and the guess cylinder's centres found in ``image`` against where they
    project around ``target_id`` and ``guess_id`` for ``camera`` (a Camera).

    ``exclude``: pixels that may look like a marker but are none
    (:func:`marker_exclusions`).  A check passes when the centre found is within
    ``max_offset_px`` (default ``MAX_OFFSET_FRACTION`` of the width) of the expected
    one.  With no object (None or ""), it passes when no block has that marker around
    it.  A marker mostly out of view or under the overlay is not checked.  A failed
    check names the block that has the marker instead (``nearest_id``), if any.
    """
    tol = float(max_offset_px) if max_offset_px is not None else MAX_OFFSET_FRACTION * camera.width
    exclude = np.zeros(image.shape[:2], bool) if exclude is None else exclude
    checks = []
    for marker, oid, rgb in (("ring", target_id, style.ring_rgb), ("guess", guess_id, style.guess_rgb)):
        mask = marker_mask(image, rgb) & ~exclude

        def marker_on(o: str, mask=mask, marker=marker):
            """The centre of the marker found around ``o`` (None: none there)."""
            expected, found, seen = find_around(mask, camera, world, o, marker, exclude)
            ok = found is not None and seen >= MIN_VISIBLE_FRACTION and math.dist(expected, found) <= tol
            return found if ok else None

        oid = oid or None
        if oid is None:
            others = [o for o in world.objects if marker_on(o) is not None]
            checks.append(MarkerCheck(marker, None, None, None, math.nan, tol, others[0] if others else None,
                                      not others, "none expected" + (f", but one is on {others[0]}" if others else "")))
            continue
        expected, found, seen = find_around(mask, camera, world, oid, marker, exclude)
        if expected is None or seen < MIN_VISIBLE_FRACTION:
            checks.append(MarkerCheck(marker, oid, expected, None, math.nan, tol, None, True,
                                      f"of {oid} mostly out of view or under the overlay, not checked"))
            continue
        if found is not None and math.dist(expected, found) <= tol:
            checks.append(MarkerCheck(marker, oid, expected, found, math.dist(expected, found), tol, oid, True))
            continue
        # Not on its block: on which one, if any?
        on = next(((o, c) for o in world.objects if o != oid and (c := marker_on(o)) is not None), None)
        if on is not None:
            found = on[1]
        if found is None:
            checks.append(MarkerCheck(marker, oid, expected, None, math.nan, tol, None, False, f"of {oid} not found"))
        else:
            checks.append(MarkerCheck(marker, oid, expected, found, math.dist(expected, found), tol,
                                      on[0] if on else None, False))
    return tuple(checks)


# -- verdict --------------------------------------------------------------------------
def verdict_line(label: str, comparison: ImageComparison | None, markers, *, min_psnr_db: float,
                 diff_path=None) -> tuple[bool, str]:
    """``(passed, one line)``: PASS/FAIL, the label, the PSNR against its minimum, the
    worst region, each marker's offset and the diff image's path."""
    parts = []
    ok = all(m.ok for m in markers)
    if comparison is not None:
        ok &= comparison.psnr_db >= min_psnr_db
        if comparison.identical:
            parts.append(f"PSNR inf dB (identical, min {min_psnr_db:g})")
        else:
            u0, v0, u1, v1 = comparison.worst_region
            rel = ">=" if comparison.psnr_db >= min_psnr_db else "<"
            parts.append(f"PSNR {comparison.psnr_db:.2f} dB {rel} {min_psnr_db:g}, "
                         f"{100 * comparison.changed_fraction:.2f} % changed, worst region "
                         f"x {u0}-{u1} y {v0}-{v1} at {comparison.worst_psnr_db:.1f} dB")
    if markers:
        parts.append("; ".join(m.describe() for m in markers) + f" (max {markers[0].max_offset_px:.1f} px)")
    if diff_path is not None:
        parts.append(f"diff {diff_path}")
    return ok, f"{'PASS' if ok else 'FAIL'} {label}: " + "; ".join(parts)
