"""Fixtures of the preview tests: one scene, its World and the preview's stage, shared by the package."""
from __future__ import annotations

import numpy as np
import pytest

from demo.participants.scene import make_scene
from planner import World
from planner.preview import PreviewStage
from tests.planner.preview.pixels import ik_plan


@pytest.fixture(scope="package")
def rows():
    return make_scene(np.random.default_rng(0), "p00")


@pytest.fixture(scope="package")
def world(rows):
    with World(rows) as w:
        yield w


@pytest.fixture(scope="package")
def stage(world):
    with PreviewStage(world) as s:
        yield s


@pytest.fixture(scope="package")
def plan(world, rows):
    return ik_plan(world, rows[6]["object_id"])
