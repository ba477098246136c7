"""What the holograms show: the target's orange ring, the guess's white cylinder,
the ghost arms along the plan and, in views from outside the head, the head box
and the blue disc where its facing ray meets the table; plus the thin outlines
drawn over everything at full resolution.
"""
from __future__ import annotations

import math

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from fusion.data.head_pose import check_head_pose, head_rotation
from planner.preview.camera import BOX_CORNER_BITS, Camera
from planner.preview.holograms import Holograms
from planner.preview.lines import circle_points, draw_polyline
from planner.preview.style import Style
from robot_assets import catalog

# Marker geometry (m): around the block's footprint circle.
RING_GAP, RING_WIDTH, RING_LIFT = 0.010, 0.014, 0.0015
CYLINDER_GAP, CYLINDER_EXTRA_HEIGHT = 0.006, 0.025
HEAD_BOX_HALF_EXTENTS = (0.015, 0.08, 0.05)  # a flat rectangle facing along the head's x
HEAD_DISC_RADIUS, HEAD_DISC_THICKNESS = 0.03, 0.002


def _rgba(rgb) -> list[float]:
    return [*(np.array(rgb) / 255.0), 1]


def guess_cylinder_height(geometry: catalog.BlockGeometry) -> float:
    """Height of the guess's cylinder around a block: over its studs, and a little more."""
    return geometry.height + catalog.STUD_HEIGHT + CYLINDER_EXTRA_HEIGHT


def place_markers(holo: Holograms, world, guess_id, target_id, style: Style) -> None:
    """Shows the ring around ``target_id`` and the cylinder around ``guess_id`` (None or "": none)."""
    for oid, kind in ((target_id, "ring"), (guess_id, "guess")):
        if oid in (None, ""):
            continue
        geo = world.geometry_of(oid)
        pos, _ = world.object_pose(oid)
        r = geo.footprint_radius
        if kind == "ring":
            def make(client, r=r):
                obj = holo.assets.annulus_obj(r + RING_GAP, r + RING_GAP + RING_WIDTH)
                return p.createVisualShape(p.GEOM_MESH, fileName=str(obj), meshScale=[1, 1, 1],
                                           rgbaColor=_rgba(style.ring_rgb), physicsClientId=client)
            body = holo.marker("ring", (round(r, 5), style.ring_rgb), make)
            holo.place(body, (pos[0], pos[1], RING_LIFT), alpha=style.ring_alpha, radius=r + RING_GAP + RING_WIDTH)
        else:
            height = guess_cylinder_height(geo)

            def make(client, r=r, height=height):
                return p.createVisualShape(p.GEOM_CYLINDER, radius=r + CYLINDER_GAP, length=height,
                                           rgbaColor=_rgba(style.guess_rgb), physicsClientId=client)
            body = holo.marker("guess", (round(r, 5), round(height, 5), style.guess_rgb), make)
            holo.place(body, (pos[0], pos[1], 0.5 * height), alpha=style.guess_alpha,
                       radius=math.hypot(r + CYLINDER_GAP, 0.5 * height))


def place_ghosts(holo: Holograms, configurations, style: Style) -> None:
    """Shows a ghost arm at each configuration, tinted ``style.ghost_rgb``, opacity rising
    from ``style.ghost_alpha[0]`` (first) to ``[1]`` (last)."""
    lo, hi = style.ghost_alpha
    n = len(configurations)
    for k, q in enumerate(configurations):
        body = holo.ghost(k, style.ghost_rgb)
        holo.set_joints(body, q)
        holo.place(body, holo.base[0], holo.base[1], alpha=lo + (hi - lo) * (k / max(1, n - 1)))


def head_ray_hit(head_pose) -> np.ndarray | None:
    """Where the head's facing ray meets the table top (None: it does not, or off the table)."""
    xyz, roll, pitch, yaw = check_head_pose(head_pose)
    facing = head_rotation(roll, pitch, yaw)[:, 0]
    if facing[2] >= -1e-6:
        return None
    hit = xyz + facing * (-xyz[2] / facing[2])
    half_x, half_y = 0.5 * catalog.TABLE_SIZE[0], 0.5 * catalog.TABLE_SIZE[1]
    if abs(hit[0]) > half_x or abs(hit[1]) > half_y:
        return None
    return hit


def place_head(holo: Holograms, head_pose, style: Style) -> np.ndarray | None:
    """Shows the head box at the head pose and the disc where its facing ray meets the
    table; returns that point (or None, and no disc)."""
    xyz, roll, pitch, yaw = check_head_pose(head_pose)
    body = holo.marker("head", style.head_rgb, lambda client: p.createVisualShape(
        p.GEOM_BOX, halfExtents=list(HEAD_BOX_HALF_EXTENTS), rgbaColor=_rgba(style.head_rgb),
        physicsClientId=client))
    quat = Rotation.from_matrix(head_rotation(roll, pitch, yaw)).as_quat()  # x, y, z, w as PyBullet takes it
    holo.place(body, xyz, quat.tolist(), alpha=style.head_alpha, radius=float(np.linalg.norm(HEAD_BOX_HALF_EXTENTS)))
    hit = head_ray_hit(head_pose)
    if hit is None:
        return None
    disc = holo.marker("head_disc", style.head_ray_rgb, lambda client: p.createVisualShape(
        p.GEOM_CYLINDER, radius=HEAD_DISC_RADIUS, length=HEAD_DISC_THICKNESS, rgbaColor=_rgba(style.head_ray_rgb),
        physicsClientId=client))
    holo.place(disc, (hit[0], hit[1], 0.5 * HEAD_DISC_THICKNESS), alpha=style.head_disc_alpha,
               radius=HEAD_DISC_RADIUS + HEAD_DISC_THICKNESS)
    return hit


def draw_head(img: np.ndarray, cam: Camera, head_pose, hit, style: Style) -> None:
    """The facing ray up to ``hit`` (when not None) and the head box's edges, at full
    resolution (the box's half-resolution fill alone looks jagged)."""
    xyz, roll, pitch, yaw = check_head_pose(head_pose)
    if hit is not None:
        draw_polyline(img, cam, np.array([xyz, hit]), style.head_ray_rgb, 1)
    r = head_rotation(roll, pitch, yaw)
    corners = xyz + ((BOX_CORNER_BITS * 2.0 - 1.0) * np.asarray(HEAD_BOX_HALF_EXTENTS)) @ r.T
    for i in range(8):
        for bit in (1, 2, 4):
            j = i | bit
            if j != i:
                draw_polyline(img, cam, corners[[i, j]], style.head_rgb, 1)


def draw_marker_outlines(img: np.ndarray, cam: Camera, world, guess_id, target_id, style: Style) -> None:
    """Thin outlines of the guess cylinder and the target ring drawn over everything, so a
    ghost arm in front never hides which block is marked (holograms are not occluded)."""
    if target_id not in (None, ""):
        pos, _ = world.object_pose(target_id)
        r = world.geometry_of(target_id).footprint_radius + RING_GAP + RING_WIDTH
        draw_polyline(img, cam, circle_points(pos, r, RING_LIFT), style.ring_rgb, 1)
    if guess_id not in (None, ""):
        pos, _ = world.object_pose(guess_id)
        geo = world.geometry_of(guess_id)
        r = geo.footprint_radius + CYLINDER_GAP
        height = guess_cylinder_height(geo)
        for z in (0.0, height):
            draw_polyline(img, cam, circle_points(pos, r, z), style.guess_rgb, 1)
        d = np.asarray(cam.eye, float)[:2] - pos[:2]
        if np.linalg.norm(d) > r:  # the silhouette's two vertical edges
            side = np.array([-d[1], d[0]]) / np.linalg.norm(d) * r
            for sgn in (-1.0, 1.0):
                x, y = pos[:2] + sgn * side
                draw_polyline(img, cam, np.array([[x, y, 0.0], [x, y, height]]), style.guess_rgb, 1)
