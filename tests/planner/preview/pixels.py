"""Helpers of the preview's pixel checks: a synthetic plan, masks of changed pixels
and readings of the belief bars, all from the images alone."""
from __future__ import annotations

import math
from types import SimpleNamespace

import cv2
import numpy as np
import pybullet as p

from planner.preview.overlay import BAR_BACKGROUND_RGB
from planner.preview.style import DEFAULT_STYLE
from robot_assets import catalog

SMALL = (320, 240)


def ik_plan(world, object_id, n=12, duration=1.5):
    """A PickPlan stand-in: joint-space line from home to an IK solution above a block."""
    pos, _ = world.object_pose(object_id)
    goal = p.calculateInverseKinematics(
        world.robot, world.grasp_link, [pos[0], pos[1], pos[2] + 0.03], p.getQuaternionFromEuler((math.pi, 0, 0)),
        maxNumIterations=200, residualThreshold=1e-5, physicsClientId=world.client)[:7]
    q = np.linspace(world.home, np.array(goal), n)
    return SimpleNamespace(waypoints=q, times=np.linspace(0.0, duration, n), ee_path=world.ee_positions(q),
                           object_id=object_id)


def diff_mask(a, b, thr=12):
    return np.abs(a.astype(np.int16) - b.astype(np.int16)).max(axis=2) > thr


def near(mask, uv, radius):
    """Number of mask pixels within ``radius`` px of ``uv``."""
    vs, us = np.nonzero(mask)
    return int(np.sum((us + 0.5 - uv[0]) ** 2 + (vs + 0.5 - uv[1]) ** 2 <= radius**2))


def hsv(img):
    return cv2.cvtColor(img, cv2.COLOR_RGB2HSV).astype(float)


def component_centroid(mask, uv):
    n, labels = cv2.connectedComponents(mask.astype(np.uint8))
    lab = labels[int(uv[1]), int(uv[0])]
    if lab == 0:
        return None
    vs, us = np.nonzero(labels == lab)
    return np.array([us.mean() + 0.5, vs.mean() + 0.5])


def colour_mask(img, colour):
    r, g, b = (np.array(catalog.RGBA[colour][:3]) * 255).astype(np.uint8)
    hue = hsv(np.array([[[r, g, b]]], np.uint8))[0, 0, 0]
    h = hsv(img)
    dh = np.abs(h[..., 0] - hue)
    dh = np.minimum(dh, 180 - dh)
    return (dh < 6) & (h[..., 1] > 120) & (h[..., 2] > 40)


def threshold_marks(img, style=DEFAULT_STYLE) -> list[float]:
    """Where each belief bar of a rendered image is marked, as a fraction of the bar:
    the marker column (``style.threshold_rgb``) against the bar's own pixel run
    (background, fills and marker) in the middle row of the marker's segment."""
    h, w = img.shape[:2]
    top_left = img[: h // 2, : w // 2]
    marker = np.all(top_left == style.threshold_rgb, axis=2)
    bar_colours = [BAR_BACKGROUND_RGB, style.threshold_rgb, style.ring_rgb, style.guess_rgb, (170, 170, 170)]
    is_bar = np.zeros(marker.shape, bool)
    for rgb in bar_colours:
        is_bar |= np.all(top_left == rgb, axis=2)
    rows = np.flatnonzero(marker.any(axis=1))
    out = []
    for seg in np.split(rows, np.flatnonzero(np.diff(rows) > 1) + 1) if len(rows) else []:
        v = int(seg[len(seg) // 2])
        (u,) = np.flatnonzero(marker[v])  # one marker column per bar
        left = right = u
        while left > 0 and is_bar[v, left - 1]:
            left -= 1
        while right + 1 < is_bar.shape[1] and is_bar[v, right + 1]:
            right += 1
        out.append((u - left) / (right - left))
    return out
