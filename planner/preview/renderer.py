"""Which PyBullet renderer draws the preview, and one camera image from it.

``"tiny"`` is PyBullet's TinyRenderer on the CPU (the default, what the tests
use); ``"egl"`` loads PyBullet's ``eglRenderer`` plugin into the preview's own
clients as they are created (the plugin must be loaded before any body is);
``"auto"`` picks EGL when the plugin exists and a GPU is present.
"""
from __future__ import annotations

import importlib.util
import math
import os

import numpy as np
import pybullet as p

from planner.preview.camera import Camera

RENDERERS = ("tiny", "egl", "auto")

# TinyRenderer lighting, passed explicitly so the numpy-drawn table (backdrop.py) matches it.
LIGHT_DIRECTION = (0.4, -0.3, 1.0)  # toward the light, world frame
AMBIENT, DIFFUSE, SPECULAR = 0.6, 0.35, 0.05
EGL_WARM_UP_IMAGES = 2  # see connect()


def egl_plugin() -> str | None:
    """The path of PyBullet's eglRenderer plugin, or None when it is not installed."""
    spec = importlib.util.find_spec("eglRenderer")
    return spec.origin if spec is not None and spec.origin else None


def gpu_present() -> bool:
    """Whether a GPU device node is visible (NVIDIA or a DRM render node)."""
    if os.path.exists("/dev/nvidia0"):
        return True
    try:
        return any(n.startswith("renderD") for n in os.listdir("/dev/dri"))
    except OSError:
        return False


def resolve_renderer(renderer: str) -> str:
    """``"tiny"`` or ``"egl"``: ``"auto"`` is EGL when the plugin exists and a GPU is present
    (or MRFETCH_RENDERER=egl), else the TinyRenderer."""
    if renderer not in RENDERERS:
        raise ValueError(f"unknown renderer {renderer!r}; choose from {', '.join(RENDERERS)}")
    if renderer != "auto":
        return renderer
    forced = os.environ.get("MRFETCH_RENDERER", "")
    if forced in ("tiny", "egl"):
        return forced
    return "egl" if egl_plugin() is not None and gpu_present() else "tiny"


def connect(renderer: str) -> int:
    """A new DIRECT PyBullet client for ``renderer`` ("tiny" or "egl"); for EGL with the plugin loaded."""
    c = p.connect(p.DIRECT)
    if renderer == "egl":
        plugin = egl_plugin()
        if plugin is None:
            disconnect([c])
            raise RuntimeError("renderer='egl': PyBullet's eglRenderer plugin is not installed; "
                               "use renderer='tiny'")
        if p.loadPlugin(plugin, "_eglRendererPlugin", physicsClientId=c) < 0:
            disconnect([c])
            raise RuntimeError("renderer='egl': loading PyBullet's eglRenderer plugin failed "
                               "(no EGL device?); use renderer='tiny'")
        # The plugin's first two images of a client are lit differently from every later one
        # (its shadows start with the third), so two throwaway images make every render of
        # the client alike.
        for _ in range(EGL_WARM_UP_IMAGES):
            p.getCameraImage(4, 4, renderer=p.ER_BULLET_HARDWARE_OPENGL, physicsClientId=c)
    return c


def disconnect(clients) -> None:
    """Disconnects PyBullet clients, ignoring those already gone."""
    for c in clients:
        try:
            p.disconnect(physicsClientId=c)
        except p.error:
            pass


def capture(client: int, renderer: str, cam: Camera, window=None, scale: float = 1.0):
    """RGB ``(h, w, 3) uint8``, depth buffer ``(h, w) float32`` and segmentation
    ``(h, w) int32`` of the camera's image of ``client``, or of the pixel
    rectangle ``window = (u0, v0, u1, v1)`` of it (same depth values as the full
    image), rendered with ``scale`` times as many pixels per side."""
    view, proj = cam.pybullet_matrices()
    if window is None:
        window = cam.full_window
    u0, v0, u1, v1 = window
    width, height = max(1, int(math.ceil((u1 - u0) * scale))), max(1, int(math.ceil((v1 - v0) * scale)))
    if window != cam.full_window:
        # Off-axis sub-frustum: scale and shift NDC x, y; z and w (so depth) unchanged.
        sx, sy = (u1 - u0) / cam.width, (v1 - v0) / cam.height
        cx, cy = (u0 + u1) / cam.width - 1.0, 1.0 - (v0 + v1) / cam.height
        t = np.array([[1 / sx, 0, 0, -cx / sx], [0, 1 / sy, 0, -cy / sy], [0, 0, 1, 0], [0, 0, 0, 1]])
        proj = (t @ cam.projection_matrix()).T.reshape(-1).tolist()
    if renderer == "tiny":
        kw = dict(renderer=p.ER_TINY_RENDERER, lightDirection=list(LIGHT_DIRECTION), shadow=0,
                  lightAmbientCoeff=AMBIENT, lightDiffuseCoeff=DIFFUSE, lightSpecularCoeff=SPECULAR)
    else:
        kw = dict(renderer=p.ER_BULLET_HARDWARE_OPENGL)
    _, _, rgba, depth, seg = p.getCameraImage(width, height, view, proj, physicsClientId=client, **kw)
    rgba = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
    depth = np.asarray(depth, dtype=np.float32).reshape(height, width)
    seg = np.asarray(seg, dtype=np.int32).reshape(height, width)
    return rgba[..., :3], depth, seg
