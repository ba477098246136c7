"""Shared fixtures.  MRFETCH_TEST_SEED replays a failing randomised test.

Hypothesis profiles (HYPOTHESIS_PROFILE): "dev" (the default: 200 examples a
test), "ci" (500, what .ci/run chooses) and "explore" (5000, new inputs each run).
"dev" and "ci" are derandomized, so every run tries the same examples and a CI
failure replays exactly; "explore" looks further and prints how to reproduce
what it finds.
"""
from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

SEED = int(os.environ.get("MRFETCH_TEST_SEED", "0"))

_FUZZ = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.register_profile("dev", max_examples=200, derandomize=True, database=None, **_FUZZ)
settings.register_profile("ci", max_examples=500, derandomize=True, database=None, print_blob=True, **_FUZZ)
settings.register_profile("explore", max_examples=5000, derandomize=False, print_blob=True, **_FUZZ)
HYPOTHESIS_PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "dev")
settings.load_profile(HYPOTHESIS_PROFILE)


def pytest_report_header(config):
    return (f"mrfetch test seed: {SEED} (set MRFETCH_TEST_SEED to replay); hypothesis profile: "
            f"{HYPOTHESIS_PROFILE} ({settings().max_examples} examples a test)")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(SEED)
