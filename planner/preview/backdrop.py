"""Room, floor and table, drawn with numpy and OpenCV instead of PyBullet.

The table's large triangles are the slowest part of a TinyRenderer frame (about
60 ms of a 640x480 one), so the backdrop is drawn from the table body's own box
visuals as OpenCV polygons, shaded with the TinyRenderer's lighting formula and
clipped at the near plane; the scene render is pasted over it where its
segmentation mask has a body.
"""
from __future__ import annotations

import cv2
import numpy as np
import pybullet as p

from planner.preview.camera import Camera
from planner.preview.renderer import AMBIENT, DIFFUSE, LIGHT_DIRECTION
from robot_assets import catalog

ROOM_TOP, ROOM_BOTTOM = (70, 74, 82), (128, 132, 140)  # wall gradient (RGB)
FLOOR_RGB = (96, 92, 88)
FLOOR_HALF_SIZE = 6.0  # m
BOX_FACES = ((0, +1), (0, -1), (1, +1), (1, -1), (2, +1), (2, -1))  # (axis, side)


def table_boxes(world) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """The world table's box visuals as (centre (3,), rotation (3, 3), half extents (3,),
    RGB 0-1 (3,)), lowest top face first (so top faces are drawn last)."""
    pos, orn = p.getBasePositionAndOrientation(world.table, physicsClientId=world.client)
    rb = np.array(p.getMatrixFromQuaternion(orn, physicsClientId=world.client)).reshape(3, 3)
    boxes = []
    for vs in p.getVisualShapeData(world.table, physicsClientId=world.client):
        if vs[2] != p.GEOM_BOX:
            continue
        rl = np.array(p.getMatrixFromQuaternion(vs[6], physicsClientId=world.client)).reshape(3, 3)
        boxes.append((np.asarray(pos) + rb @ np.asarray(vs[5]), rb @ rl, 0.5 * np.asarray(vs[3]),
                      np.asarray(vs[7][:3])))
    boxes.sort(key=lambda b: b[0][2] + abs(b[1] @ b[2])[2])
    return boxes


def shade(rgb, normal) -> np.ndarray:
    """The TinyRenderer's ambient + diffuse shading of a face colour (0-1) with that normal."""
    light = np.asarray(LIGHT_DIRECTION, float)
    light /= np.linalg.norm(light)
    k = AMBIENT + DIFFUSE * max(0.0, float(np.dot(normal, light)))
    return np.clip(np.asarray(rgb, float) * k, 0.0, 1.0)


def clip_near(poly_cam: np.ndarray, near: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a camera-space polygon to z <= -near."""
    out = []
    n = len(poly_cam)
    for i in range(n):
        a, b = poly_cam[i], poly_cam[(i + 1) % n]
        ina, inb = a[2] <= -near, b[2] <= -near
        if ina:
            out.append(a)
        if ina != inb:
            t = (-near - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out)


def fill_polygon(img: np.ndarray, cam: Camera, pts_world: np.ndarray, rgb255) -> None:
    """Fills a planar world polygon in ``img`` (anti-aliased), clipped at the near plane."""
    cam_pts = np.c_[pts_world, np.ones(len(pts_world))] @ cam.view_matrix().T
    cam_pts = clip_near(cam_pts[:, :3], cam.near)
    if len(cam_pts) < 3:
        return
    clip = np.c_[cam_pts, np.ones(len(cam_pts))] @ cam.projection_matrix().T
    ndc = clip[:, :2] / clip[:, 3:4]
    uv = np.c_[(ndc[:, 0] + 1.0) * 0.5 * cam.width, (1.0 - ndc[:, 1]) * 0.5 * cam.height]
    uv = np.clip(uv, -1e5, 1e5)
    cv2.fillPoly(img, [np.round(uv * 16.0).astype(np.int32)], tuple(int(c) for c in rgb255),
                 lineType=cv2.LINE_AA, shift=4)


def backdrop(boxes, cam: Camera) -> np.ndarray:
    """The room's wall gradient, the floor and the table ``boxes`` (from :func:`table_boxes`)
    seen by ``cam``, as an RGB image ``(H, W, 3) uint8``."""
    w, h = cam.width, cam.height
    t = np.linspace(0.0, 1.0, h)[:, None]
    col = ((1.0 - t) * np.array(ROOM_TOP, float) + t * np.array(ROOM_BOTTOM, float)).astype(np.uint8)
    img = cv2.resize(col[:, None, :], (w, h), interpolation=cv2.INTER_NEAREST)
    eye = np.asarray(cam.eye, float)
    z_floor = -catalog.TABLE_HEIGHT
    s = FLOOR_HALF_SIZE
    floor = np.array([[-s, -s, z_floor], [s, -s, z_floor], [s, s, z_floor], [-s, s, z_floor]], float)
    if eye[2] > z_floor:
        fill_polygon(img, cam, floor, shade(np.array(FLOOR_RGB) / 255.0, (0, 0, 1)) * 255)
    for centre, rot, half, rgb in boxes:
        for axis, sign in BOX_FACES:
            normal = sign * rot[:, axis]
            face_c = centre + normal * half[axis]
            if np.dot(eye - face_c, normal) <= 0.0:
                continue  # back face
            a, b = [i for i in range(3) if i != axis]
            ea, eb = rot[:, a] * half[a], rot[:, b] * half[b]
            quad = np.array([face_c - ea - eb, face_c + ea - eb, face_c + ea + eb, face_c - ea + eb])
            fill_polygon(img, cam, quad, shade(rgb, normal) * 255)
    return img
