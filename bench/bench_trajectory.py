"""Trajectory timing: toppra's time-optimal parameterisation against stop-at-every-waypoint trapezoids.

Over every block of 10 seeded simulator scenes (the picks of bench_planner.py)
each pick is planned once with the default planner (the geometric path does not
depend on the timing) and its carry to the handover zone is planned as
``execute`` does (``planner.execute.choreography``).  The same segments are then
timed both ways, rest to rest per segment, under the Panda's velocity and
acceleration limits scaled by ``TimingConfig`` (50%), and the script prints,
per method and as ratios toppra / trapezoids:

- motion duration: the pick (``PickPlan.duration_s``, transfer + approach),
  total and per pick, and every motion of the execution (pick, retreat, carry,
  descend, rise) with ``execution_time_s``'s holds;
- parameterisation time (pick and retreat trajectories and the plan's sampled
  waypoints, as plan_pick's "parameterise" stage) and planning time (plan_pick's
  IK and transfer stages plus that);
- the robot's busy time per commit (planning + pick motion, demo/loop/robot_cost.py);

and re-checks every trajectory against the limits on a 1 ms sampling (finite
differences) and the sampled waypoints with the dense 0.01 rad collision check.

    PYTHONPATH=. python bench/bench_trajectory.py [--scenes 10]
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numpy as np
from toppra.algorithm import TOPPRA
from toppra.constraint import JointAccelerationConstraint, JointVelocityConstraint
from toppra.interpolator import AbstractGeometricPath

from demo.participants.scene import make_scene
from planner import World, first_collision, panda, plan_pick
from planner.execute import Choreography, choreography
from planner.trajectory import TimingConfig, Trajectory

CHECK_DT = 1e-3  # s, the sampling of the limit re-check

_STAGES = 100  # toppra grid stages per segment (plus a curve's spline knots)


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
    |q'(s) s'| <= v_max and |q'(s) s'' + q''(s) s'^2| <= a_max, with piecewise constant
    path acceleration between grid points (those of a uniform grid and the curve's spline
    knots, where q''(s) has its kinks)."""
    grid = np.unique(np.r_[np.linspace(0.0, 1.0, _STAGES + 1), segment.knots])
    v_max, a_max = np.asarray(v_max, float), np.asarray(a_max, float)
    constraints = [JointVelocityConstraint(np.c_[-v_max, v_max]), JointAccelerationConstraint(np.c_[-a_max, a_max])]
    algorithm = TOPPRA(constraints, _SegmentPath(segment), gridpoints=grid, solver_wrapper="seidel",
                       parametrizer="ParametrizeConstAccel")
    timed = algorithm.compute_trajectory(0.0, 0.0)
    if timed is None:
        raise ValueError(f"toppra could not time the segment {segment.q0.round(4).tolist()} -> "
                         f"{segment.q1.round(4).tolist()} ({algorithm.problem_data.return_code}); "
                         "check that v_max and a_max are positive")
    return timed


class ToppraTrajectory:
    """Segments with time-optimal rest-to-rest parameterisations, back to back;
    evaluate with position/velocity/acceleration(t)."""

    def __init__(self, segments, v_max, a_max):
        self.segments = list(segments)
        if not self.segments:
            raise ValueError("Trajectory needs at least one segment")
        self.v_max, self.a_max = np.asarray(v_max, float), np.asarray(a_max, float)
        self.timings = [time_optimal(s, self.v_max, self.a_max) for s in self.segments]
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


METHODS = {"trapezoids": Trajectory, "toppra": ToppraTrajectory}


def _limit_ratios(traj, v_lim, a_lim) -> tuple[float, float]:
    """Largest |velocity| / limit and |acceleration| / limit over any joint, by finite
    differences of positions sampled every CHECK_DT."""
    t = np.arange(0.0, traj.duration + CHECK_DT, CHECK_DT)
    q = traj.position(t)
    v = np.diff(q, axis=0) / CHECK_DT
    a = np.diff(q, n=2, axis=0) / CHECK_DT**2
    return float(np.max(np.abs(v) / v_lim)), float(np.max(np.abs(a) / a_lim))


def measure(scenes: int) -> dict:
    timing = TimingConfig()
    out = {m: {k: [] for k in ("pick_s", "execution_s", "param_s", "planning_s", "busy_s", "v_ratio", "a_ratio",
                               "collisions")} for m in METHODS}
    picks = 0
    for seed in range(scenes):
        rows = make_scene(np.random.default_rng(seed), "p00")
        with World(rows) as world:
            v_lim, a_lim = world.v_max * timing.velocity_scale, world.a_max * timing.acceleration_scale
            for r in rows:
                plan = plan_pick(world, r["object_id"], seed=seed)
                moves = choreography(world, plan, seed=seed)
                geometric_s = plan.stage_times_s["ik"] + plan.stage_times_s["rrt_simplify"]
                picks += 1
                for name, method in METHODS.items():
                    res = out[name]
                    t0 = time.perf_counter()
                    pick = method(plan.trajectory.segments, v_lim, a_lim)
                    method(plan.retreat.segments, v_lim, a_lim)
                    _, waypoints = pick.sample(timing.sample_dt)
                    param = time.perf_counter() - t0
                    steps = tuple(s if s.motion is None else dataclasses.replace(
                        s, motion=method(s.motion.segments, v_lim, a_lim)) for s in moves.steps)
                    res["pick_s"].append(pick.duration)
                    res["execution_s"].append(Choreography(steps, moves.carry_planner).sim_time_s)
                    res["param_s"].append(param)
                    res["planning_s"].append(geometric_s + param)
                    res["busy_s"].append(geometric_s + param + pick.duration)
                    ratios = np.array([_limit_ratios(s.motion, v_lim, a_lim) for s in steps if s.motion is not None])
                    res["v_ratio"].append(ratios[:, 0].max())
                    res["a_ratio"].append(ratios[:, 1].max())
                    # Fingers open as during the pick (the carry's planning left them closed in the checker).
                    hit = first_collision(world, waypoints, 0.01, fingers=panda.FINGER_OPEN)
                    res["collisions"].append(hit is not None)
    return {"picks": picks, **{m: {k: np.array(v) for k, v in res.items()} for m, res in out.items()}}


def report(res: dict) -> None:
    base, new = res["trapezoids"], res["toppra"]
    print(f"{res['picks']} picks; limits: 50% of the Panda's velocity and acceleration limits")
    print(f"{'':44s}{'trapezoids':>12s}{'toppra':>12s}{'toppra/trap.':>14s}")

    def row(label, key, scale=1.0, fmt="{:.3f}", agg=np.median):
        b, n = agg(base[key]) * scale, agg(new[key]) * scale
        print(f"{label:44s}{fmt.format(b):>12s}{fmt.format(n):>12s}{n / b:>14.3f}")

    row("pick motion, total (s)", "pick_s", fmt="{:.1f}", agg=np.sum)
    row("pick motion, median (s)", "pick_s")
    row("pick motion, p95 (s)", "pick_s", agg=lambda x: np.percentile(x, 95))
    row("execution (motions + holds), total (s)", "execution_s", fmt="{:.1f}", agg=np.sum)
    row("execution, median (s)", "execution_s")
    row("parameterisation, median (ms)", "param_s", 1e3, "{:.2f}")
    row("parameterisation, p95 (ms)", "param_s", 1e3, "{:.2f}", agg=lambda x: np.percentile(x, 95))
    row("planning time, median (ms)", "planning_s", 1e3, "{:.1f}")
    row("busy per commit (plan + pick), median (s)", "busy_s")
    per_pick = new["pick_s"] / base["pick_s"]
    print(f"per-pick duration ratio toppra/trapezoids: median {np.median(per_pick):.3f}  "
          f"min {per_pick.min():.3f}  max {per_pick.max():.3f}")
    saved = base["busy_s"] - new["busy_s"]
    print(f"busy time saved per commit by toppra: median {np.median(saved) * 1e3:.0f} ms "
          f"(min {saved.min() * 1e3:.0f}, max {saved.max() * 1e3:.0f})")
    for name in ("trapezoids", "toppra"):
        m = res[name]
        print(f"[{name}] limit re-check at {CHECK_DT * 1e3:.0f} ms: max |v|/limit {m['v_ratio'].max():.4f}  "
              f"max |a|/limit {m['a_ratio'].max():.4f}; waypoints in collision: {int(m['collisions'].sum())}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=10)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    t0 = time.perf_counter()
    report(measure(args.scenes))
    print(f"wall time {time.perf_counter() - t0:.0f} s; load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
