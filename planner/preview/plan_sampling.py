"""Arm configurations taken from a planned pick: where the ghosts stand, what a clip frame shows."""
from __future__ import annotations

import numpy as np


def plan_arrays(plan) -> tuple[np.ndarray, np.ndarray]:
    """The plan's waypoints ``(K, 7)`` and times ``(K,)``, checked."""
    try:
        q = np.asarray(plan.waypoints, dtype=float)
        t = np.asarray(plan.times, dtype=float)
    except AttributeError:
        raise TypeError("plan must have waypoints (K, 7) and times (K,) (a planner.PickPlan)") from None
    if q.ndim != 2 or q.shape[1] != 7 or len(q) < 1 or t.shape != (len(q),):
        raise ValueError(f"plan: waypoints must be (K, 7) and times (K,); got {q.shape} and {t.shape}")
    if len(t) > 1 and np.any(np.diff(t) < 0):
        raise ValueError("plan: times must not decrease")
    return q, t


def plan_ee_path(plan, q: np.ndarray, forward_kinematics) -> np.ndarray:
    """The plan's ``ee_path (K, 3)``, or ``forward_kinematics(q)`` when it has none of that shape."""
    ee = getattr(plan, "ee_path", None)
    if ee is not None:
        ee = np.asarray(ee, dtype=float)
        if ee.shape == (len(q), 3):
            return ee
    return forward_kinematics(q)


def path_fractions(n_ghosts: int) -> np.ndarray:
    """Where along the end-effector path (fraction of its length) the ghosts stand:
    evenly spaced, ending at the goal, the start left to the real arm."""
    return np.arange(1, n_ghosts + 1) / n_ghosts if n_ghosts > 0 else np.zeros(0)


def configurations_along(plan, fractions, ee_path: np.ndarray | None = None) -> np.ndarray:
    """Arm configurations (n, 7) at fractions of the end-effector path length of a
    plan (joint-space interpolation between its waypoints)."""
    q, _ = plan_arrays(plan)
    ee = np.asarray(plan.ee_path if ee_path is None else ee_path, dtype=float)
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(ee, axis=0), axis=1))]
    if s[-1] <= 0.0:  # the hand does not move: spread by waypoint index
        s = np.arange(len(q), dtype=float)
    if s[-1] <= 0.0:
        return np.repeat(q[:1], len(fractions), axis=0)
    target = np.clip(np.asarray(fractions, float), 0.0, 1.0) * s[-1]
    return np.stack([np.interp(target, s, q[:, j]) for j in range(7)], axis=1)


def configurations_at(plan, t) -> np.ndarray:
    """Arm configurations (n, 7) at times ``t`` of a plan (linear between waypoints)."""
    q, times = plan_arrays(plan)
    t = np.atleast_1d(np.asarray(t, float))
    if len(q) == 1:
        return np.repeat(q, len(t), axis=0)
    return np.stack([np.interp(t, times, q[:, j]) for j in range(7)], axis=1)
