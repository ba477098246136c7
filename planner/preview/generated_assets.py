"""Files the preview writes for PyBullet to load: the ghost Panda's URDF and the ring mesh.

They live in a temporary folder owned by a :class:`GeneratedAssets` (one per
:class:`planner.preview.PreviewStage`), removed by :meth:`GeneratedAssets.close`
or when the object is garbage-collected.  The text of each file is a pure
function of its parameters.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pybullet_data

from planner import panda


def ghost_urdf_text() -> str:
    """The Panda URDF with its collision meshes as visuals (coarse and fast to rasterise),
    its mesh paths absolute so that it loads from any folder."""
    src = Path(pybullet_data.getDataPath()) / panda.URDF
    text = src.read_text().replace("meshes/visual/", "meshes/collision/")
    return text.replace("package://", f"{src.parent.as_posix()}/")


def annulus_obj_text(r0: float, r1: float, n: int = 48) -> str:
    """A flat ring from radius ``r0`` to ``r1`` (z = 0, facing +z) in ``n`` segments, as OBJ text."""
    lines = []
    for ang in np.linspace(0.0, 2.0 * np.pi, n, endpoint=False):
        lines += [f"v {r0 * np.cos(ang):.6f} {r0 * np.sin(ang):.6f} 0",
                  f"v {r1 * np.cos(ang):.6f} {r1 * np.sin(ang):.6f} 0"]
    lines.append("vn 0 0 1")
    for i in range(n):
        j = (i + 1) % n
        a0, a1, b0, b1 = 2 * i + 1, 2 * i + 2, 2 * j + 1, 2 * j + 2
        lines += [f"f {a0}//1 {a1}//1 {b1}//1", f"f {a0}//1 {b1}//1 {b0}//1"]
    return "\n".join(lines) + "\n"


class GeneratedAssets:
    """A temporary folder of generated asset files, each written once on first use."""

    def __init__(self):
        self._folder = tempfile.TemporaryDirectory(prefix="mrfetch-preview-")

    @property
    def folder(self) -> Path:
        return Path(self._folder.name)

    def _file(self, name: str, make_text) -> Path:
        path = self.folder / name
        if not path.is_file():
            path.write_text(make_text())
        return path

    def ghost_urdf(self) -> Path:
        """See :func:`ghost_urdf_text`."""
        return self._file("panda_ghost.urdf", ghost_urdf_text)

    def annulus_obj(self, r0: float, r1: float, n: int = 48) -> Path:
        """See :func:`annulus_obj_text`.  A file rather than ``createVisualShape(vertices=...)``,
        which the EGL renderer cannot draw."""
        return self._file(f"ring_{r0:.5f}_{r1:.5f}_{n}.obj", lambda: annulus_obj_text(r0, r1, n))

    def close(self) -> None:
        self._folder.cleanup()
