"""argparse types shared by the ``mrfetch`` commands.  Only argparse here: every
command's parser is built at start-up, so this module must stay light."""
from __future__ import annotations

import argparse


def threshold_arg(text: str) -> float:
    """A decision threshold in (0, 1]."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text!r}") from None
    if not 0.0 < v <= 1.0:
        raise argparse.ArgumentTypeError(f"the threshold must be in (0, 1], got {text!r}")
    return v


def _int_at_least(text: str, minimum: int, expected: str, too_small: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
    if v < minimum:
        raise argparse.ArgumentTypeError(f"{too_small}, got {v}")
    return v


def seed_arg(text: str) -> int:
    """A random seed: an integer >= 0."""
    return _int_at_least(text, 0, "a non-negative integer", "the seed must be >= 0")


def positive_arg(text: str) -> int:
    """An integer >= 1 (a count)."""
    return _int_at_least(text, 1, "a positive integer", "expected a positive integer")
