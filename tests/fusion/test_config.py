"""The threshold's range is checked in one place, fusion.config.check_threshold,
and everything that takes a threshold in fusion/ goes through it."""
import math

import pytest

from fusion.config import FilterConfig, check_threshold
from fusion.evaluation.sweep import sweep_thresholds


@pytest.mark.parametrize("bad", [0, 0.0, -0.1, 1.0000001, 1.5, math.nan, math.inf])
def test_a_threshold_outside_0_1_is_refused(bad):
    with pytest.raises(ValueError, match=r"FilterConfig.threshold must be in \(0, 1\]"):
        FilterConfig(threshold=bad)
    with pytest.raises(ValueError, match=r"the sweep's start must be in \(0, 1\]"):
        sweep_thresholds(start=bad, stop=1.0)


def test_a_threshold_that_is_no_number_is_refused():
    with pytest.raises(ValueError, match=r"x must be a number in \(0, 1\], got 'high'"):
        check_threshold("high", "x")
    with pytest.raises(ValueError, match="FilterConfig.threshold must be a number"):
        FilterConfig(threshold=None)


@pytest.mark.parametrize("good", [1e-9, 0.5, 0.85, 1.0, "0.9"])
def test_a_threshold_in_0_1_is_kept_as_a_float(good):
    assert check_threshold(good) == float(good)
    assert isinstance(check_threshold(good), float)
    assert FilterConfig(threshold=float(good)).threshold == float(good)
