"""Robot-side assets: the table, Lego-like blocks and the block catalogue.

The catalogue (:mod:`robot_assets.catalog`) is the single source of truth for the
colours, shapes and sizes that the participant simulator may place and that the
planner and the renderer can build.  Asset files are located relative to this
package, never relative to the working directory.
"""
from __future__ import annotations

from pathlib import Path

ASSET_DIR = Path(__file__).resolve().parent


def asset_path(name: str) -> Path:
    """Absolute path of an asset file shipped in this package."""
    path = ASSET_DIR / name
    if not path.exists():
        raise FileNotFoundError(f"robot_assets: no asset named {name!r} in {ASSET_DIR}")
    return path


def block_file(shape: str, size: str) -> str:
    """File name of the URDF of a block (written by :mod:`robot_assets.build_urdfs`)."""
    return f"block_{shape}_{size}.urdf"


def block_path(shape: str, size: str) -> Path:
    """Absolute path of a block's URDF."""
    return asset_path(block_file(shape, size))
