"""Pick planning and execution over every block of 10 seeded simulator scenes.

Prints the planning success rate, the median and 95th percentile of planning
time (IK + plan + simplify + parameterise) and the motion cost, for the
default planner (straight joint motion checked first, RRTConnect when it is
blocked) and for the baseline of always growing RRTConnect trees, run in the
same process; then executes every default plan in physics and prints the pick
success rate (lifted >= 5 cm and released in the handover zone).

    PYTHONPATH=. python bench/bench_planner.py [--scenes 10] [--no-execute]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from demo.participants.scene import make_scene
from planner import PlanConfig, PlanningError, World, execute, plan_pick


def run_planning(scenes: int, config: PlanConfig, do_execute: bool):
    times, costs, failures, planners, stages = [], [], [], [], []
    executed, exec_fail = 0, []
    for seed in range(scenes):
        rows = make_scene(np.random.default_rng(seed), "p00")
        with World(rows) as world:
            for r in rows:
                oid = r["object_id"]
                try:
                    plan = plan_pick(world, oid, seed=seed, config=config)
                except PlanningError as exc:
                    failures.append((seed, oid, exc.reason))
                    continue
                times.append(plan.planning_time_s)
                stages.append(list(plan.stage_times_s.values()))
                planners.append(plan.planner)
                costs.append((plan.joint_path_length_rad, plan.ee_path_length_m, plan.duration_s))
                if do_execute:
                    result = execute(world, plan, seed=seed)
                    executed += 1
                    if not result.success:
                        exec_fail.append((seed, oid, result.reason))
                    world.reset_objects()
    return dict(times=np.array(times), costs=np.array(costs), failures=failures, planners=planners,
                stages=np.array(stages), executed=executed, exec_fail=exec_fail)


def report(name: str, res: dict, n_blocks: int) -> None:
    t = res["times"] * 1e3
    ok = len(t)
    print(f"[{name}] planned {ok}/{n_blocks} ({100 * ok / n_blocks:.1f}%)  failures: {res['failures']}")
    print(f"[{name}] planning time ms: median {np.median(t):.1f}  p95 {np.percentile(t, 95):.1f}  max {t.max():.1f}")
    st = res["stages"] * 1e3
    print(f"[{name}] stages ms (median/p95): IK+approach {np.median(st[:, 0]):.1f}/{np.percentile(st[:, 0], 95):.1f}"
          f"  transfer+simplify {np.median(st[:, 1]):.1f}/{np.percentile(st[:, 1], 95):.1f}"
          f"  parameterise {np.median(st[:, 2]):.1f}/{np.percentile(st[:, 2], 95):.1f}")
    c = res["costs"]
    print(f"[{name}] motion cost (median): joint path {np.median(c[:, 0]):.2f} rad  ee path {np.median(c[:, 1]):.3f} m"
          f"  duration {np.median(c[:, 2]):.2f} s")
    direct = sum(p == "direct" for p in res["planners"])
    print(f"[{name}] transfers: {direct} straight, {len(res['planners']) - direct} RRTConnect")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=10)
    ap.add_argument("--no-execute", action="store_true")
    args = ap.parse_args()
    n_blocks = 16 * args.scenes

    t0 = time.perf_counter()
    base = run_planning(args.scenes, PlanConfig(direct_first=False), False)
    report("baseline: RRTConnect always", base, n_blocks)
    t1 = time.perf_counter()
    res = run_planning(args.scenes, PlanConfig(), not args.no_execute)
    report("default", res, n_blocks)
    ratio = np.median(base["times"]) / np.median(res["times"])
    ratio95 = np.percentile(base["times"], 95) / np.percentile(res["times"], 95)
    print(f"speed-up of the default over the baseline: median x{ratio:.1f}, p95 x{ratio95:.1f}")
    if not args.no_execute:
        ok = res["executed"] - len(res["exec_fail"])
        print(f"execution: {ok}/{res['executed']} picks succeeded ({100 * ok / max(1, res['executed']):.1f}%)"
              f"  failures: {res['exec_fail']}")
    print(f"wall time: baseline {t1 - t0:.0f} s, default (with execution) {time.perf_counter() - t1:.0f} s")


if __name__ == "__main__":
    main()
