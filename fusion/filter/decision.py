"""The paper's decision rule on beliefs, for the replay, the evaluation and the live loop.

After every row of a request:

1. :func:`commit`: the robot commits to the most believed object when its belief
   has reached the threshold (and the robot is ready: not busy with a preview).
2. A wrong guess is excluded: :func:`exclude` sets its belief to 0 for the rest of
   the request and renormalises; evidence keeps being fused.
3. :func:`force`: at the request's last row, if no guess was right, the robot
   guesses the most believed object still a candidate.

The functions take beliefs (..., N) with any batch dimensions, as
:mod:`fusion.filter.bayes`; on one row (N,) they give scalars::

    slot, belief, voluntary = commit(p, threshold)
    if voluntary and slot != answer: p, active = exclude(p, active, slot)
"""
from __future__ import annotations

import numpy as np

from fusion.filter.bayes import renormalise


def _at(p: np.ndarray, slot):
    return np.take_along_axis(p, np.asarray(slot)[..., None], axis=-1)[..., 0]


def commit(p: np.ndarray, threshold, ready=True):
    """(slot, belief, voluntary): the most believed object, its belief, and whether
    the robot commits to it (belief >= ``threshold`` and ``ready``).  Ties go to
    the first object."""
    slot = np.argmax(p, axis=-1)
    belief = _at(p, slot)
    return slot, belief, (belief >= threshold) & ready


def force(p: np.ndarray, active: np.ndarray):
    """(slot, belief, possible): the forced guess at a request's end, the most
    believed object among the ``active`` ones; ``possible`` is False where none
    is left (then there is no guess)."""
    masked = np.where(active, p, -1.0)
    slot = np.argmax(masked, axis=-1)
    return slot, _at(masked, slot), np.any(active, axis=-1)


def exclude(p: np.ndarray, active: np.ndarray, slot):
    """(belief, active) after a wrong guess of ``slot``: the object is no longer a
    candidate and the rest is renormalised (new arrays; the inputs are kept)."""
    active = np.array(active, dtype=bool)
    np.put_along_axis(active, np.asarray(slot)[..., None], False, axis=-1)
    return renormalise(p, active), active
