"""Time parameterisation of joint paths within velocity and acceleration limits.

A path is a chain of segments, each a curve q(s), s in [0, 1]: straight joint
segments (the planner's simplified path, exactly the motions it checked for
collisions) and smooth curves (the Cartesian straight-line approach, a cubic
spline through its IK samples).  Each segment gets toppra's time-optimal
rest-to-rest parameterisation s(t) under
    |q'(s) s'| <= v_max,   |q'(s) s'' + q''(s) s'^2| <= a_max
(on a straight segment that is the trapezoid; on a curve the speed follows the
local curvature instead of the worst case: bench/bench_trajectory.py, 23% less
pick motion than trapezoids).  Stopping at the corners is what keeps the executed
motion on the checked path (a spline through the corners would cut them);
corners are few after simplification.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from toppra.algorithm import TOPPRA
from toppra.constraint import JointAccelerationConstraint, JointVelocityConstraint
from toppra.interpolator import AbstractGeometricPath, propose_gridpoints

_GRID = 64  # samples per curve used to bound q'(s) and q''(s)


@dataclass(frozen=True)
class TimingConfig:
    """Fractions of the Panda's datasheet limits a plan may use.

    velocity_scale, acceleration_scale : in (0, 1]; 0.5 leaves headroom for
        position control to track the reference in physics.
    sample_dt : spacing (s) of the sampled waypoints of a plan.
    """

    velocity_scale: float = 0.5
    acceleration_scale: float = 0.5
    sample_dt: float = 0.02

    def __post_init__(self):
        for name in ("velocity_scale", "acceleration_scale"):
            v = getattr(self, name)
            if not 0.0 < v <= 1.0:
                raise ValueError(f"TimingConfig.{name} must be in (0, 1], got {v}")
        if not self.sample_dt > 0:
            raise ValueError(f"TimingConfig.sample_dt must be > 0, got {self.sample_dt}")


class LinearSegment:
    """q(s) = q0 + s (q1 - q0)."""

    knots = np.array([0.0, 1.0])  # where the derivatives may change abruptly: only the ends

    def __init__(self, q0, q1):
        self.q0, self.q1 = np.asarray(q0, float), np.asarray(q1, float)
        self.dq = self.q1 - self.q0

    def position(self, s):
        return self.q0 + np.multiply.outer(s, self.dq)

    def d1(self, s):
        return np.broadcast_to(self.dq, np.shape(s) + self.dq.shape)

    def d2(self, s):
        return np.zeros(np.shape(s) + self.dq.shape)

    def bounds(self):
        """Largest |q'(s)| and |q''(s)| per joint."""
        return np.abs(self.dq), np.zeros_like(self.dq)


class CurveSegment:
    """A C2 cubic spline through ``points`` (N x 7), parametrised by normalised chord length."""

    def __init__(self, points):
        pts = np.asarray(points, float)
        chord = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
        if chord[-1] <= 0:
            raise ValueError("CurveSegment: points do not move")
        self.spline = CubicSpline(chord / chord[-1], pts, bc_type="natural")
        self.q0, self.q1 = pts[0], pts[-1]
        self.knots = self.spline.x  # q''(s) is piecewise linear between them

    def position(self, s):
        return self.spline(s)

    def d1(self, s):
        return self.spline(s, 1)

    def d2(self, s):
        return self.spline(s, 2)

    def bounds(self):
        """Largest |q'(s)| and |q''(s)| per joint (on a grid of _GRID points)."""
        s = np.linspace(0.0, 1.0, _GRID)
        return np.abs(self.d1(s)).max(axis=0), np.abs(self.d2(s)).max(axis=0)


class _SegmentPath(AbstractGeometricPath):
    """A segment q(s), s in [0, 1], as toppra's geometric path."""

    def __init__(self, segment):
        self.segment = segment

    def __call__(self, path_positions, order=0):
        s = np.asarray(path_positions, float)
        return (self.segment.position, self.segment.d1, self.segment.d2)[order](s)

    @property
    def dof(self) -> int:
        return self.segment.q0.size

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([0.0, 1.0])


def time_optimal(segment, v_max, a_max):
    """toppra's time-optimal rest-to-rest parameterisation of one segment under
    |q'(s) s'| <= v_max and |q'(s) s'' + q''(s) s'^2| <= a_max.

    The limits are imposed at grid points, with constant path acceleration between
    them: toppra's curvature-adapted grid (steps of at most 0.01 in s, halved where
    the path bends) plus the spline's knots, where q''(s) has kinks.  Between grid
    points the limits hold within 0.1% on a 1 ms re-check (bench/bench_trajectory.py,
    tests).
    """
    path = _SegmentPath(segment)
    grid = np.unique(np.r_[propose_gridpoints(path, max_seg_length=0.01), segment.knots])
    v_max, a_max = np.asarray(v_max, float), np.asarray(a_max, float)
    constraints = [JointVelocityConstraint(np.c_[-v_max, v_max]), JointAccelerationConstraint(np.c_[-a_max, a_max])]
    algorithm = TOPPRA(constraints, path, gridpoints=grid, solver_wrapper="seidel",
                       parametrizer="ParametrizeConstAccel")
    timed = algorithm.compute_trajectory(0.0, 0.0)
    if timed is None:
        raise ValueError(f"toppra could not time the segment {segment.q0.round(4).tolist()} -> "
                         f"{segment.q1.round(4).tolist()} ({algorithm.problem_data.return_code}); "
                         "check that v_max and a_max are positive")
    return timed


class Trajectory:
    """Segments timed rest to rest, back to back; evaluate with position/velocity/acceleration(t).

    ``time_segment(segment, v_max, a_max)`` times one segment: it returns an
    object with ``duration`` and ``__call__(t, order)`` (joint positions,
    velocities or accelerations at times t in [0, duration]), as toppra's
    parameterised paths do; :func:`time_optimal` by default (the benchmark
    passes its trapezoid baseline).
    """

    def __init__(self, segments, v_max, a_max, *, time_segment=None):
        self.segments = list(segments)
        if not self.segments:
            raise ValueError("Trajectory needs at least one segment")
        self.v_max, self.a_max = np.asarray(v_max, float), np.asarray(a_max, float)
        time_segment = time_optimal if time_segment is None else time_segment
        self.timings = [time_segment(s, self.v_max, self.a_max) for s in self.segments]
        self.starts = np.r_[0.0, np.cumsum([tm.duration for tm in self.timings])]
        self.duration = float(self.starts[-1])

    def _eval(self, t, order):
        t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, self.duration)
        k = np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.segments) - 1)
        out = np.empty((t.size, self.segments[0].q0.size))
        for i in np.unique(k):
            m = k == i
            tm = self.timings[i]
            out[m] = tm(np.clip(t[m] - self.starts[i], 0.0, tm.duration), order)
        return out

    def position(self, t):
        return self._eval(t, 0)

    def velocity(self, t):
        return self._eval(t, 1)

    def acceleration(self, t):
        return self._eval(t, 2)

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Times (K,) at most ``dt`` apart, including every segment boundary, and positions (K, 7)."""
        times = [np.linspace(a, b, max(2, int(np.ceil((b - a) / dt)) + 1))[:-1]
                 for a, b in zip(self.starts[:-1], self.starts[1:])]
        t = np.r_[np.concatenate(times), self.duration]
        return t, self.position(t)


def polyline_segments(path: np.ndarray) -> list[LinearSegment]:
    """Straight segments between consecutive distinct rows of ``path``."""
    path = np.asarray(path, float)
    keep = np.r_[True, np.any(np.abs(np.diff(path, axis=0)) > 1e-12, axis=1)]
    path = path[keep]
    return [LinearSegment(a, b) for a, b in zip(path[:-1], path[1:])]
