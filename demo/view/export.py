"""A static copy of a request's page: one self-contained HTML file.

viser's scene serializer (``ViserServer.get_scene_serializer``) records the scene
messages with the time between them, and ``StateSerializer.as_html`` inlines the
recording (zstd-compressed, base64) into viser's bundled client (one HTML file of
about 0.8 MB, its JavaScript inline).  The page then plays the recording in the
browser with viser's own playback bar, from ``file://`` or any static host, without
Python or a network.

What it holds: everything in the 3D scene (table, blocks, the Panda and its motion,
head and finger rays, fixation marks, the planned path, the belief bars beside the
blocks, the subtitle and the robot's phase as labels), played at ``fps`` frames a
second of request time.  What it does not hold: the side panel (the slider with its
marks, the belief table and plot), because viser's serializer records scene messages
only, not GUI ones.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import viser

from demo.view.scene import ViewerPage
from demo.view.timeline import RequestTimeline
from fusion.data import atomic

EXPORT_FILE = "index.html"
DEFAULT_FPS = 10.0


def export_html(timeline: RequestTimeline, out_dir, *, fps: float = DEFAULT_FPS) -> Path:
    """Writes ``out_dir/index.html`` (atomically) and returns its path."""
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps!r}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    # A private server on an ephemeral loopback port: the serializer needs one, no client connects.
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        page = ViewerPage(server, timeline)
        page.show(timeline.start_t)
        recording = server.get_scene_serializer()
        dt = 1.0 / fps
        for t in np.arange(timeline.start_t, timeline.end_t + dt, dt):
            page.show(float(t))
            recording.insert_sleep(dt)
        html = recording.as_html()
    finally:
        server.stop()
    path = out_dir / EXPORT_FILE
    with atomic.replacing(path) as tmp:
        Path(tmp).write_text(html, encoding="utf-8")
    return path
