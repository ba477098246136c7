"""Pick planning and execution over every block of seeded simulator scenes, and of
seeded scenes with tight neighbours.

Prints the planning success rate, the median and 95th percentile of planning
time (IK + plan + simplify + parameterise) and the motion cost, for the
default planner (straight joint motion checked first, RRTConnect when it is
blocked; grasp yaws sampled, fingers opened to the block plus a margin) and,
run in the same process, for two baselines: always growing RRTConnect trees,
and the grasps the planner used before (fingers fully open; a box only across
its width, a round brick at quarter turns).  Then executes every default plan in
physics and prints the pick success rate (lifted >= 5 cm and released in the
handover zone).  With ``--tight N`` the same for N scenes of
tests/planner/tight_scenes.py (neighbours 5 to 7.5 cm centre to centre), with
the planner's reasons for the blocks it refuses.

    PYTHONPATH=. python bench/bench_planner.py [--scenes 10] [--tight 0] [--no-execute]
"""
from __future__ import annotations

import argparse
import collections
import os
import time

import numpy as np

from demo.participants.scene import make_scene
from planner import PlanConfig, PlanningError, World, execute, plan_pick
from tests.planner.tight_scenes import PREVIOUS_GRASPS, tight_scene


def simulator_scenes(n: int):
    return [make_scene(np.random.default_rng(seed), "p00") for seed in range(n)]


def tight_scenes(n: int):
    return [tight_scene(seed) for seed in range(n)]


def _empty() -> dict:
    return {"times": [], "costs": [], "failures": [], "refusal_times": [], "planners": [], "stages": [], "executed": 0,
            "exec_fail": []}


def run_planning(scenes, configs: dict[str, PlanConfig], execute_with: str | None) -> dict[str, dict]:
    """Plans every block with each of ``configs`` in turn (interleaved, so that the
    machine's load weighs on all alike); executes the plans of ``execute_with``."""
    out = {name: _empty() for name in configs}
    for seed, rows in enumerate(scenes):
        with World(rows) as world:
            for r in rows:
                oid = r["object_id"]
                for name, config in configs.items():
                    res = out[name]
                    t0 = time.perf_counter()
                    try:
                        plan = plan_pick(world, oid, seed=seed, config=config)
                    except PlanningError as exc:
                        res["failures"].append((seed, oid, exc.reason, exc.detail))
                        res["refusal_times"].append(time.perf_counter() - t0)
                        continue
                    res["times"].append(plan.planning_time_s)
                    res["stages"].append(list(plan.stage_times_s.values()))
                    res["planners"].append(plan.planner)
                    res["costs"].append((plan.joint_path_length_rad, plan.ee_path_length_m, plan.duration_s))
                    if name == execute_with:
                        result = execute(world, plan, seed=seed)
                        res["executed"] += 1
                        if not result.success:
                            res["exec_fail"].append((seed, oid, result.reason))
                        world.reset_objects()
    for res in out.values():
        for k in ("times", "costs", "stages", "refusal_times"):
            res[k] = np.array(res[k])
    return out


def report(name: str, res: dict, n_blocks: int, *, details: bool = False) -> None:
    t = res["times"] * 1e3
    ok = len(t)
    reasons = collections.Counter(f[2] for f in res["failures"])
    print(f"[{name}] planned {ok}/{n_blocks} ({100 * ok / n_blocks:.1f}%)  failures: {dict(reasons)}")
    if len(res["refusal_times"]):
        rt = res["refusal_times"] * 1e3
        print(f"[{name}] time to refuse ms: median {np.median(rt):.1f}  p95 {np.percentile(rt, 95):.1f}"
              f"  max {rt.max():.1f}")
    if details:
        for seed, oid, reason, detail in res["failures"]:
            print(f"    scene {seed} {oid}: {reason}: {detail}")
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


def ratio(name: str, base: dict, res: dict) -> None:
    r50 = np.median(res["times"]) / np.median(base["times"])
    r95 = np.percentile(res["times"], 95) / np.percentile(base["times"], 95)
    print(f"planning time of the default / {name}: median x{r50:.2f}, p95 x{r95:.2f}")


def executed(name: str, res: dict) -> None:
    ok = res["executed"] - len(res["exec_fail"])
    print(f"[{name}] execution: {ok}/{res['executed']} picks succeeded ({100 * ok / max(1, res['executed']):.1f}%)"
          f"  failures: {res['exec_fail']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=10, help="simulator scenes (seeds 0..N-1)")
    ap.add_argument("--tight", type=int, default=0, help="tight-neighbour scenes (seeds 0..N-1)")
    ap.add_argument("--no-execute", action="store_true")
    args = ap.parse_args()
    print(f"load average at the start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")

    t0 = time.perf_counter()
    scenes = simulator_scenes(args.scenes)
    n_blocks = sum(len(s) for s in scenes)
    configs = {"baseline: RRTConnect always": PlanConfig(direct_first=False),
               "baseline: previous grasps": PlanConfig(grasp=PREVIOUS_GRASPS), "default": PlanConfig()}
    out = run_planning(scenes, configs, None if args.no_execute else "default")
    for name, res in out.items():
        report(name, res, n_blocks)
    for name in list(configs)[:2]:
        ratio(name.removeprefix("baseline: "), out[name], out["default"])
    if not args.no_execute:
        executed("default", out["default"])
    print(f"wall time: {time.perf_counter() - t0:.0f} s")

    if args.tight:
        scenes = tight_scenes(args.tight)
        n_blocks = sum(len(s) for s in scenes)
        configs = {"tight scenes, previous grasps": PlanConfig(grasp=PREVIOUS_GRASPS),
                   "tight scenes, default": PlanConfig()}
        out = run_planning(scenes, configs, None if args.no_execute else "tight scenes, default")
        for name, res in out.items():
            report(name, res, n_blocks, details=name.endswith("default"))
        ratio("previous grasps (tight scenes; each over the blocks it planned)", *out.values())
        if not args.no_execute:
            executed("tight scenes, default", out["tight scenes, default"])
    print(f"load average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
