"""Ambiguous table scenes: Lego-like blocks in twins on a jittered grid.

Every block has at least one twin identical in colour, shape and size, so speech
alone cannot resolve a request.  Blocks sit on a 4x4 grid (x pitch 0.12 m, y
pitch 0.16 m, jitter +-JITTER) inside robot_assets.catalog.WORKSPACE_* with yaw
within +-MAX_YAW, which keeps them reachable and graspable by the Panda.
"""
from __future__ import annotations

import numpy as np

from robot_assets import catalog

GRID_X = np.linspace(catalog.WORKSPACE_X[0] + 0.02, catalog.WORKSPACE_X[1] - 0.02, 4)
GRID_Y = np.linspace(catalog.WORKSPACE_Y[0] + 0.02, catalog.WORKSPACE_Y[1] - 0.02, 4)
JITTER = 0.012
MAX_YAW = 0.25


def make_scene(rng: np.random.Generator, participant_id: str, n_objects: int = 16, copies: int = 2) -> list[dict]:
    """Rows of objects.csv for one participant's scene.

    ``n_objects`` blocks of ``n_objects // copies`` distinct (colour, shape,
    size) types, ``copies`` of each; ``n_objects`` must be a multiple of
    ``copies`` (>= 2) and at most the 16 grid cells.
    """
    if copies < 2:
        raise ValueError("copies must be >= 2: every block needs a twin")
    if n_objects % copies or not (2 <= n_objects <= GRID_X.size * GRID_Y.size):
        raise ValueError(f"n_objects={n_objects} must be a multiple of copies={copies} and at most 16")
    types = [(c, s, z) for c in catalog.COLOURS for s in catalog.SHAPES for z in catalog.SIZES]
    chosen = rng.choice(len(types), size=n_objects // copies, replace=False)
    kinds = [types[i] for i in chosen for _ in range(copies)]
    cells = rng.permutation(GRID_X.size * GRID_Y.size)[:n_objects]
    rows = []
    for k, ((colour, shape, size), cell) in enumerate(zip(kinds, cells)):
        gx, gy = GRID_X[cell // GRID_Y.size], GRID_Y[cell % GRID_Y.size]
        x = gx + rng.uniform(-JITTER, JITTER)
        y = gy + rng.uniform(-JITTER, JITTER)
        yaw = 0.0 if shape == "cylinder" else rng.uniform(-MAX_YAW, MAX_YAW)
        rows.append(
            {
                "participant_id": participant_id,
                "object_id": f"o{k:02d}",
                "x": round(float(x), 4),
                "y": round(float(y), 4),
                "z": round(catalog.centre_height(shape, size), 4),
                "colour": colour,
                "shape": shape,
                "size": size,
                "yaw": round(float(yaw), 4),
            }
        )
    return rows
