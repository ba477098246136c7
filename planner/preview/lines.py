"""World-space lines drawn over a rendered image with OpenCV, at full resolution."""
from __future__ import annotations

import cv2
import numpy as np

from planner.preview.camera import Camera, project


def draw_polyline(img: np.ndarray, cam: Camera, pts: np.ndarray, rgb, thickness: int) -> None:
    """Draws the world polyline ``pts (N, 3)`` into ``img`` (in place, anti-aliased),
    broken where a point is behind the camera."""
    uv = project(cam, pts)
    ok = np.all(np.isfinite(uv), axis=1)
    runs, cur = [], []
    for good, q in zip(ok, uv):
        if good:
            cur.append(q)
        elif cur:
            runs.append(cur)
            cur = []
    if cur:
        runs.append(cur)
    for run in runs:
        if len(run) >= 2:
            arr = np.clip(np.round(np.asarray(run) * 16.0), -2e6, 2e6).astype(np.int32)
            cv2.polylines(img, [arr], False, tuple(int(c) for c in rgb), thickness, cv2.LINE_AA, shift=4)


def circle_points(centre, radius: float, z: float, n: int = 48) -> np.ndarray:
    """A closed horizontal circle ``(n + 1, 3)`` around ``centre[:2]`` at height ``z``."""
    a = np.linspace(0.0, 2.0 * np.pi, n + 1)
    return np.c_[centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), np.full(n + 1, z)]
