"""The preview's own resources for one World: :class:`PreviewStage`.

It owns one PyBullet client holding both layers (the scene mirror and the
holograms), the generated asset files they load and the table's backdrop boxes;
the World itself is only read.  Close it (or use it as a context manager) to
disconnect the client and remove the files; they are also freed when the stage
is garbage-collected.

One client, not one per layer: with PyBullet's eglRenderer plugin loaded in two
DIRECT clients of a process, bodies created in one change what the other draws
(bullet3 issues 3318 and 2507: EGL instances do not share a process), so after a
stage's first render the mirror's Panda was drawn wrong.  Each layer is rendered
alone, the other's bodies parked out of the picture meanwhile.
"""
from __future__ import annotations

import weakref

from planner.preview.backdrop import table_boxes
from planner.preview.camera import Camera
from planner.preview.generated_assets import GeneratedAssets
from planner.preview.holograms import Holograms
from planner.preview.mirror import SceneMirror, parked
from planner.preview.renderer import connect, disconnect, resolve_renderer


def _free(clients: list[int], assets: GeneratedAssets) -> None:
    disconnect(clients)
    assets.close()


class PreviewStage:
    """The preview's mirror of ``world`` for ``renderer`` ("tiny", "egl" or "auto",
    see :func:`planner.preview.resolve_renderer`); pass it to
    :func:`planner.preview.render_preview` and :func:`planner.preview.render_clip`."""

    def __init__(self, world, renderer: str = "tiny"):
        if world.closed:
            raise ValueError("PreviewStage: the World is closed")
        self.world = world
        self.renderer = resolve_renderer(renderer)
        self.assets = GeneratedAssets()
        clients: list[int] = []
        self._finalizer = weakref.finalize(self, _free, clients, self.assets)
        try:
            clients.append(connect(self.renderer))
            self.client = clients[0]
            self.mirror = SceneMirror(world, self.client, self.renderer)
            self.holograms = Holograms(self.client, self.renderer, self.assets, self.mirror.base, world.arm_joints,
                                       world.grasp_link)
        except BaseException:
            self.close()
            raise
        self.table_boxes = table_boxes(world)

    @property
    def closed(self) -> bool:
        return not self._finalizer.alive

    def sync(self) -> None:
        """Moves the mirror to the world's current block poses and joint angles."""
        if self.closed:
            raise ValueError("render: the PreviewStage is closed; make a new one")
        if self.world.closed:
            raise ValueError("render: the World is closed")
        self.mirror.sync(self.world)

    def capture_scene(self, cam: Camera, window=None):
        """RGB, depth buffer and segmentation of the mirror alone, the holograms parked
        (see :func:`planner.preview.renderer.capture`)."""
        with parked(self.client, self.holograms.bodies()):
            return self.mirror.capture(cam, window)

    def capture_holograms(self, cam: Camera, window=None, scale: float = 1.0):
        """RGB, depth buffer and segmentation of the holograms alone, the mirror parked."""
        with parked(self.client, self.mirror.bodies()):
            return self.holograms.capture(cam, window, scale)

    def close(self) -> None:
        """Disconnects the stage's PyBullet client and removes its generated files (idempotent)."""
        self._finalizer()

    def __enter__(self) -> "PreviewStage":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"PreviewStage({self.world!r}, renderer={self.renderer!r}{', closed' if self.closed else ''})"
