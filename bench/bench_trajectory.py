"""Trajectory timing: toppra's time-optimal parameterisation (the planner's) against trapezoids.

Over every block of 10 seeded simulator scenes (the picks of bench_planner.py)
each pick is planned once with the default planner (the geometric path does not
depend on the timing) and its carry to the handover zone is planned as
``execute`` does (``planner.execute.choreography``).  The same segments are then
timed both ways, rest to rest per segment, under the Panda's velocity and
acceleration limits scaled by ``TimingConfig`` (50%): by the planner's
``Trajectory`` (toppra) and by the trapezoids it used before (kept here as the
baseline, ``TrapezoidTiming``).  The script prints, per method and as ratios
toppra / trapezoids:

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
import functools
import os
import time

import numpy as np

from demo.participants.scene import make_scene
from planner import World, first_collision, panda, plan_pick
from planner.execute import Choreography, choreography
from planner.trajectory import TimingConfig, Trajectory

CHECK_DT = 1e-3  # s, the sampling of the limit re-check

_STAGES = 100  # toppra grid stages per segment (plus a curve's spline knots)


class TrapezoidTiming:
    """The baseline (planner/trajectory.py before toppra): a rest-to-rest trapezoid in
    the path parameter whose peak rate and acceleration keep every joint within the
    limits at the segment's worst |q'(s)| and |q''(s)| (``segment.bounds()``)."""

    def __init__(self, segment, v_max, a_max):
        self.segment = segment
        d1, d2 = segment.bounds()
        moving = d1 > 1e-12
        if not moving.any():
            raise ValueError("segment does not move")
        v = float(np.min(v_max[moving] / d1[moving]))
        while True:  # shrink the peak rate until curvature leaves room for acceleration
            room = a_max - d2 * v * v
            if np.all(room > 0):
                a = float(np.min(room[moving] / d1[moving]))
                break
            v *= 0.7
        if v * v / a >= 1.0:  # triangular: never reaches v
            self.ta = (1.0 / a) ** 0.5
            self.v, self.tc = a * self.ta, 0.0
        else:
            self.ta, self.v, self.tc = v / a, v, (1.0 - v * v / a) / v
        self.a = a
        self.duration = 2 * self.ta + self.tc

    def __call__(self, t, order=0):
        t = np.clip(np.asarray(t, float), 0.0, self.duration)
        ta, tc, a, v, T = self.ta, self.tc, self.a, self.v, self.duration
        s = np.where(t < ta, 0.5 * a * t**2,
                     np.where(t < ta + tc, 0.5 * a * ta**2 + v * (t - ta), 1.0 - 0.5 * a * (T - t) ** 2))
        s = np.clip(s, 0.0, 1.0)
        sd = np.where(t < ta, a * t, np.where(t < ta + tc, v, a * (T - t)))
        sdd = np.where(t < ta, a, np.where(t < ta + tc, 0.0, -a))
        seg = self.segment
        if order == 0:
            return seg.position(s)
        if order == 1:
            return seg.d1(s) * sd[:, None]
        return seg.d1(s) * sdd[:, None] + seg.d2(s) * (sd**2)[:, None]


METHODS = {"trapezoids": functools.partial(Trajectory, time_segment=TrapezoidTiming), "toppra": Trajectory}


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
