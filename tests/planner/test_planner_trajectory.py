"""Trajectory: toppra's time-optimal rest-to-rest timing of the planner's segments."""
from __future__ import annotations

import numpy as np
import pytest

from planner import panda
from planner.trajectory import CurveSegment, LinearSegment, Trajectory, polyline_segments

V = panda.V_MAX * 0.5
A = panda.A_MAX * 0.5


def _closed_form_straight(dq, v, a) -> float:
    """Minimum rest-to-rest time along a straight joint segment: every joint moves in
    step, so the path rate is bounded by min v_i/|dq_i| and its acceleration by
    min a_i/|dq_i| (bang-bang, with a cruise if the rate limit is reached)."""
    moving = np.abs(dq) > 0
    rate = np.min(v[moving] / np.abs(dq[moving]))
    acc = np.min(a[moving] / np.abs(dq[moving]))
    if rate**2 / acc >= 1.0:  # triangular
        return 2.0 / np.sqrt(acc)
    return 1.0 / rate + rate / acc


@pytest.mark.parametrize("dq", [
    np.array([1.2, -0.8, 0.3, 0.9, 0.0, -0.5, 1.5]),   # long: reaches the velocity limit
    np.array([0.02, 0.01, -0.03, 0.0, 0.0, 0.01, 0.0]),  # short: triangular
])
def test_a_straight_segment_takes_the_closed_form_minimum_time(dq):
    q0 = panda.HOME
    traj = Trajectory([LinearSegment(q0, q0 + dq)], V, A)
    expected = _closed_form_straight(dq, V, A)
    assert expected * (1 - 1e-6) <= traj.duration <= expected * (1 + 3e-3)
    np.testing.assert_allclose(traj.position([0.0, traj.duration]), [q0, q0 + dq], atol=1e-9)
    np.testing.assert_allclose(traj.velocity([0.0, traj.duration]), 0.0, atol=1e-9)


def _curve():
    u = np.linspace(0.0, 1.0, 11)[:, None]
    bend = np.array([0.3, -0.2, 0.25, 0.1, -0.3, 0.2, 0.4])
    return CurveSegment(panda.HOME + u * np.array([0.1, 0.2, -0.1, 0.15, 0.0, -0.1, 0.05]) + np.sin(np.pi * u) * bend)


def test_a_curve_is_timed_within_the_limits_and_at_them():
    seg = _curve()
    traj = Trajectory([seg], V, A)
    dt = 1e-3
    t = np.arange(0.0, traj.duration, dt)
    q = traj.position(t)
    # Independent of toppra's own derivatives: finite differences of positions.
    v = np.diff(q, axis=0) / dt
    a = np.diff(q, n=2, axis=0) / dt**2
    assert np.all(np.abs(v) <= V * (1 + 1e-3))
    assert np.all(np.abs(a) <= A * (1 + 2e-3))
    # Time-optimal: at (almost) every instant some joint is at (near) a velocity or
    # acceleration limit; toppra imposes them at grid points, so they sag a little between.
    tight = np.maximum(np.abs(v[1:]) / V, np.abs(a) / A).max(axis=1)
    assert np.mean(tight > 0.9) >= 0.9 and np.mean(tight) >= 0.95
    # On the curve itself, and at rest at both ends.
    s = np.linspace(0.0, 1.0, 2001)
    dense = seg.position(s)
    assert np.min(np.linalg.norm(q[:, None, :] - dense[None, ::10, :], axis=2), axis=1).max() < 0.02
    np.testing.assert_allclose(traj.position([0.0, traj.duration]), [seg.q0, seg.q1], atol=1e-9)
    np.testing.assert_allclose(traj.velocity([0.0, traj.duration]), 0.0, atol=1e-9)


def test_segments_run_back_to_back_and_stop_at_the_corners():
    path = panda.HOME + np.array([[0.0] * 7, [0.4, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0], [0.4, 0.3, 0.0, 0.2, 0.0, 0.1, 0.0]])
    traj = Trajectory(polyline_segments(path), V, A)
    singles = [Trajectory([s], V, A).duration for s in polyline_segments(path)]
    np.testing.assert_allclose(np.diff(traj.starts), singles, rtol=1e-12)
    np.testing.assert_allclose(traj.position(traj.starts), path, atol=1e-9)
    np.testing.assert_allclose(traj.velocity(traj.starts), 0.0, atol=1e-9)
    times, qs = traj.sample(0.02)
    assert np.all(np.diff(times) <= 0.02 + 1e-12) and set(traj.starts) <= set(times)
    with pytest.raises(ValueError):
        Trajectory([], V, A)
