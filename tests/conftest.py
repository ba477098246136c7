"""Shared fixtures.  MRFETCH_TEST_SEED replays a failing randomised test."""
from __future__ import annotations

import os

import numpy as np
import pytest

SEED = int(os.environ.get("MRFETCH_TEST_SEED", "0"))


def pytest_report_header(config):
    return f"mrfetch test seed: {SEED} (set MRFETCH_TEST_SEED to replay)"


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(SEED)
