"""Ambiguous table scenes: Lego-like blocks in twins on a jittered grid.

Every block has at least one twin identical in colour, shape and size, so speech
alone cannot resolve a request.  Blocks sit on a 4x4 grid (x pitch 0.12 m, y
pitch 0.16 m, jitter +-JITTER) inside robot_assets.catalog.WORKSPACE_* with yaw
within +-MAX_YAW, which keeps them reachable and graspable by the Panda; a
jitter that would bring two footprints closer than MIN_GAP is redrawn.
"""
from __future__ import annotations

import numpy as np

from robot_assets import catalog

GRID_X = np.linspace(catalog.WORKSPACE_X[0] + 0.02, catalog.WORKSPACE_X[1] - 0.02, 4)
GRID_Y = np.linspace(catalog.WORKSPACE_Y[0] + 0.02, catalog.WORKSPACE_Y[1] - 0.02, 4)
JITTER = 0.012
MAX_YAW = 0.25
MIN_GAP = 0.012  # clearance between footprints (large bricks in x-neighbouring cells could touch)
MAX_TRIES = 50


def footprint(x: float, y: float, yaw: float, shape: str, size: str) -> np.ndarray:
    """(4, 2) corners of a block's footprint rectangle (a cylinder's bounding square)."""
    g = catalog.geometry(shape, size)
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * (0.5 * g.length, 0.5 * g.width)
    return local @ np.array([[c, s], [-s, c]]) + (x, y)


def separated(a: np.ndarray, b: np.ndarray, gap: float) -> bool:
    """Separating-axis test: some edge normal splits the two convex polygons
    with at least ``gap`` between them (a sufficient condition for distance >= gap)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for nx, ny in np.column_stack([-edges[:, 1], edges[:, 0]]):
            n = np.array([nx, ny]) / np.hypot(nx, ny)
            pa, pb = a @ n, b @ n
            if pa.min() - pb.max() >= gap or pb.min() - pa.max() >= gap:
                return True
    return False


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
    placed: list[np.ndarray] = []
    for k, ((colour, shape, size), cell) in enumerate(zip(kinds, cells)):
        gx, gy = GRID_X[cell // GRID_Y.size], GRID_Y[cell % GRID_Y.size]
        for attempt in range(MAX_TRIES):
            # the last try sits exactly on the grid point, axis-aligned: always clear
            last = attempt == MAX_TRIES - 1
            x = gx + (0.0 if last else rng.uniform(-JITTER, JITTER))
            y = gy + (0.0 if last else rng.uniform(-JITTER, JITTER))
            yaw = 0.0 if shape == "cylinder" or last else rng.uniform(-MAX_YAW, MAX_YAW)
            poly = footprint(round(x, 4), round(y, 4), round(yaw, 4), shape, size)
            if all(separated(poly, other, MIN_GAP) for other in placed):
                break
        placed.append(poly)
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
