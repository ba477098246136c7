"""Time parameterisation of joint paths within velocity and acceleration limits.

A path is a chain of segments, each a curve q(s), s in [0, 1]: straight joint
segments (the planner's simplified path, exactly the motions it checked for
collisions) and smooth curves (the Cartesian straight-line approach, a cubic
spline through its IK samples).  Each segment gets a rest-to-rest trapezoidal
profile s(t) whose peak speed and acceleration keep every joint within limits
along the whole segment:
    |q'(s) s'| <= v_max,   |q'(s) s'' + q''(s) s'^2| <= a_max.
Stopping at the corners is what keeps the executed motion on the checked path
(a spline through the corners would cut them); corners are few after
simplification.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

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
        s = np.linspace(0.0, 1.0, _GRID)
        return np.abs(self.d1(s)).max(axis=0), np.abs(self.d2(s)).max(axis=0)


class _Profile:
    """Rest-to-rest trapezoid covering s in [0, 1] with peak rate v and acceleration a."""

    def __init__(self, v: float, a: float):
        if v * v / a >= 1.0:  # triangular: never reaches v
            self.ta = (1.0 / a) ** 0.5
            self.v, self.tc = a * self.ta, 0.0
        else:
            self.ta, self.v, self.tc = v / a, v, (1.0 - v * v / a) / v
        self.a = a
        self.duration = 2 * self.ta + self.tc

    def __call__(self, t):
        t = np.clip(np.asarray(t, float), 0.0, self.duration)
        ta, tc, a, v, T = self.ta, self.tc, self.a, self.v, self.duration
        s = np.where(t < ta, 0.5 * a * t**2,
                     np.where(t < ta + tc, 0.5 * a * ta**2 + v * (t - ta), 1.0 - 0.5 * a * (T - t) ** 2))
        sd = np.where(t < ta, a * t, np.where(t < ta + tc, v, a * (T - t)))
        sdd = np.where(t < ta, a, np.where(t < ta + tc, 0.0, -a))
        return np.clip(s, 0.0, 1.0), sd, sdd


def _profile_for(segment, v_max, a_max) -> _Profile:
    d1, d2 = segment.bounds()
    moving = d1 > 1e-12
    if not moving.any():
        raise ValueError("segment does not move")
    v = float(np.min(v_max[moving] / d1[moving]))
    while True:  # shrink the peak rate until curvature leaves room for acceleration
        room = a_max - d2 * v * v
        if np.all(room > 0):
            a = float(np.min(room[moving] / d1[moving]))
            return _Profile(v, a)
        v *= 0.7


class Trajectory:
    """Segments with rest-to-rest profiles, back to back; evaluate with position/velocity/acceleration(t)."""

    def __init__(self, segments, v_max, a_max):
        self.segments = list(segments)
        if not self.segments:
            raise ValueError("Trajectory needs at least one segment")
        self.v_max, self.a_max = np.asarray(v_max, float), np.asarray(a_max, float)
        self.profiles = [_profile_for(s, self.v_max, self.a_max) for s in self.segments]
        self.starts = np.r_[0.0, np.cumsum([pr.duration for pr in self.profiles])]
        self.duration = float(self.starts[-1])

    def _eval(self, t, order):
        t = np.atleast_1d(np.asarray(t, float))
        k = np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.segments) - 1)
        out = np.empty((t.size, self.segments[0].q0.size))
        for i in np.unique(k):
            m = k == i
            seg, pr = self.segments[i], self.profiles[i]
            s, sd, sdd = pr(t[m] - self.starts[i])
            if order == 0:
                out[m] = seg.position(s)
            elif order == 1:
                out[m] = seg.d1(s) * sd[:, None]
            else:
                out[m] = seg.d1(s) * sdd[:, None] + seg.d2(s) * (sd**2)[:, None]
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
