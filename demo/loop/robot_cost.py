"""What guesses cost the robot, for ``mrfetch evaluate --with-robot``.

The plain evaluation counts a wrong guess as free: the filter excludes the object
and may commit again at the next row.  With the robot in the loop (docs/demo.md),
every commit costs the time to plan the pick and to play it in the preview before
the participant can answer, and a right guess then costs the physical pick and
handover.  The cost model is the demo's, per participant scene:

- the pick of each object is planned from the home configuration with a fixed
  seed (``plan_pick``), once per (participant, object): the arm is at home at
  every commit, because previews are virtual and a right pick ends the request;
- a wrong guess of object i at time t excludes i at once and blocks voluntary
  decisions until t + planning_time(i) + duration(i) (``busy_time`` for
  :func:`fusion.filter.replay.replay`), exactly the demo's rule; the forced guess at a
  request's last row is not blocked (as in the demo);
- robot time of a request = planning + preview motion of every attempt, plus the
  execution of the right one: the simulated time ``planner.execute`` takes
  (follow the pick, close, lift, carry, lower, release, rise), computed from the
  same planned trajectories without stepping physics (tested equal to a physical run).

:func:`evaluate_with_robot` runs the evaluation twice, with the cost
(``busy_time``) and without it (the plain evaluation), and reports per model the
mean attempts, the robot time and end-effector distance spent on wrong guesses,
and the total robot time per request, for both.
"""
from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed

import planner
import robot_assets
from demo.cache import entry, read_json, source_hash, write_json
from fusion.config import PAPER_MODELS, FilterConfig, check_models
from fusion.data import atomic
from fusion.evaluation.metrics import mean_se
from fusion.evaluation.report import is_finite, plus_minus
from fusion.evaluation.runner import by_threshold, run_folds
from planner import PlanningError, World, execution_time_s, plan_pick

ROBOT_PNG = "robot_cost.png"


@dataclass(frozen=True)
class RobotCostConfig:
    """seed : planner seed of every pick (and of the carry in the execution estimate).
    planning_time_s : robot time counted for planning; None (default): the measured
        wall time of ``plan_pick`` (a number makes the results machine-independent).
    execution : include the physical pick of the right guess in the robot time.
    """

    seed: int = 0
    planning_time_s: float | None = None
    execution: bool = True

    def __post_init__(self):
        if self.seed < 0:
            raise ValueError(f"RobotCostConfig.seed must be >= 0, got {self.seed!r}")
        if self.planning_time_s is not None and not self.planning_time_s >= 0.0:
            raise ValueError(f"RobotCostConfig.planning_time_s must be >= 0, got {self.planning_time_s!r}")


@dataclass(frozen=True)
class PickCost:
    """The cost of committing to one object: planning and preview motion
    (``busy_s``), path lengths, and the execution if it is the right one.
    ``reason`` is "" when planned, else the PlanningError (then the preview shows
    no motion: only the planning time is spent)."""

    object_id: str
    planning_time_s: float
    duration_s: float
    joint_path_length_rad: float
    ee_path_length_m: float
    execution_s: float
    reason: str = ""

    @property
    def planned(self) -> bool:
        return not self.reason

    @property
    def busy_s(self) -> float:
        return self.planning_time_s + self.duration_s


# ----------------------------------------------------------------------------- pick costs
#
# Every commit plans the pick from the home configuration (previews are virtual, and
# after a handover the arm returns home), and plan_pick from home is deterministic for
# a seed, so a pick is planned once per (scene, object, seed) and its cost reused by
# every request, model and threshold.  ScenePicks keeps the costs in the mrfetch cache
# (demo/cache.py, "pick-costs"), keyed on the scene, the seed and the planner's source,
# so a second run plans nothing and replays the same planning times (the one measured
# when the pick was first planned, unless planning_time_s fixes it).  A handover is
# costed with planner.execution_time_s: planner.execute's simulated time, computed
# from the same trajectories without stepping physics (tested equal to a physical run).

CACHE_FOLDER = "pick-costs"


def _yaw(obj) -> float:
    yaw = obj.get("yaw")
    return 0.0 if yaw is None or yaw == "" or yaw != yaw else round(float(yaw), 9)


def scene_key(objects, seed: int) -> str:
    """What a scene's pick costs depend on: the blocks (ids, poses, kinds), the
    planner seed and the source of the planner (but its previews) and the assets."""
    blocks = sorted((str(o["object_id"]), *(round(float(o[k]), 9) for k in ("x", "y", "z")), _yaw(o),
                     str(o["colour"]), str(o["shape"]), str(o["size"])) for o in objects)
    # Named as before demo/cache.py (its own JSON, 20 digits).  The previews' code
    # (planner/preview) does not change a plan, so it is not part of the key.
    text = json.dumps({"blocks": blocks, "seed": int(seed),
                       "code": source_hash(planner, robot_assets, skip=("preview",))})
    return hashlib.sha256(text.encode()).hexdigest()[:20]


class ScenePicks:
    """Pick costs of one scene's blocks (:class:`~demo.loop.robot_cost.PickCost`),
    each planned from home on first use; the execution time of a block only once it
    is handed over.  ``cache``: keep them on disk (see the module docstring).
    Use as a context manager (or call :meth:`close`): the world is made only when
    something must be planned, and the costs are written back on close."""

    def __init__(self, objects, seed: int = 0, planning_time_s: float | None = None, cache: bool = True):
        self.objects = list(objects)
        self.seed = int(seed)
        self.planning_time_s = planning_time_s
        self.path = entry(CACHE_FOLDER, f"{scene_key(self.objects, seed)}.json") if cache else None
        self._costs: dict[str, PickCost] = self._read()
        self._dirty = False
        self._world: World | None = None
        self._plans: dict = {}
        self.planned_ = 0  # picks planned by this object (not found in the cache)

    def _read(self) -> dict[str, PickCost]:
        try:
            return {k: PickCost(**v) for k, v in (read_json(self.path) or {}).items()}
        except TypeError:  # a damaged file: plan again (and overwrite it)
            return {}

    def _world_(self) -> World:
        if self._world is None:
            self._world = World(self.objects)
        return self._world

    def _plan(self, oid: str):
        if oid not in self._plans:
            t0 = time.perf_counter()
            try:
                self._plans[oid] = (plan_pick(self._world_(), oid, seed=self.seed), "", 0.0)
            except PlanningError as exc:
                self._plans[oid] = (None, str(exc) or exc.reason, time.perf_counter() - t0)
            self.planned_ += 1
        return self._plans[oid]

    def cost(self, oid: str) -> PickCost:
        """The cost of committing to ``oid``: planning + preview motion (execution NaN until handed over)."""
        c = self._costs.get(oid)
        if c is None:
            plan, reason, failed_after = self._plan(oid)
            if plan is None:
                c = PickCost(oid, failed_after, 0.0, 0.0, 0.0, math.nan, reason)
            else:
                c = PickCost(oid, float(plan.planning_time_s), float(plan.duration_s),
                             float(plan.joint_path_length_rad), float(plan.ee_path_length_m), math.nan)
            self._costs[oid] = c
            self._dirty = True
        if self.planning_time_s is not None:
            c = replace(c, planning_time_s=float(self.planning_time_s))
        return c

    def plan(self, oid: str):
        """The planned pick of ``oid`` (a PickPlan: its joint waypoints for a headset to
        draw), planned in this process on first use; None when it cannot be planned."""
        return self._plan(oid)[0]

    def execution_s(self, oid: str) -> float:
        """The simulated time of the handover of ``oid`` (NaN when it cannot be picked)."""
        c = self.cost(oid)
        if not c.planned:
            return math.nan
        stored = self._costs[oid]
        if math.isnan(stored.execution_s):
            plan, _, _ = self._plan(oid)
            ex = execution_time_s(self._world_(), plan, seed=self.seed)
            if math.isnan(ex):  # no carry to the handover zone: remembered as not pickable
                self._costs[oid] = replace(stored, execution_s=math.inf)
            else:
                self._costs[oid] = replace(stored, execution_s=float(ex))
            self._dirty = True
        ex = self._costs[oid].execution_s
        return ex if math.isfinite(ex) else math.nan

    def close(self) -> None:
        if self._world is not None:
            self._world.close()
            self._world = None
        if self._dirty and self.path is not None:
            write_json(self.path, {k: asdict(v) for k, v in self._costs.items()})
            self._dirty = False

    def __enter__(self) -> ScenePicks:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def scene_costs(objects, config: RobotCostConfig = RobotCostConfig(), execution_of=None) -> dict[str, PickCost]:
    """PickCost of every object of one scene (objects.csv rows), each planned from home
    now (:class:`ScenePicks` without its disk cache).  ``execution_of``: the object ids
    whose execution time is computed (default: all; the others get NaN, e.g. objects
    that are never a target)."""
    out = {}
    with ScenePicks(objects, config.seed, config.planning_time_s, cache=False) as picks:
        for o in picks.objects:
            oid = str(o["object_id"])
            c = picks.cost(oid)
            if c.planned and config.execution and (execution_of is None or oid in execution_of):
                c = replace(c, execution_s=picks.execution_s(oid))
            out[oid] = c
    return out


def _participant_costs(dataset_objects: list[dict], targets: set, config: RobotCostConfig):
    return scene_costs(dataset_objects, config, execution_of=targets)


def participant_costs(dataset, participants=None, config: RobotCostConfig = RobotCostConfig(),
                      jobs: int = 1) -> dict[str, dict[str, PickCost]]:
    """{participant: {object: PickCost}} for the scenes of ``participants`` (default all);
    the execution time only for objects that are some request's target."""
    pids = list(dataset.participants if participants is None else participants)
    tasks = []
    for pid in pids:
        tab = dataset.objects_of(pid)
        objs = [tab.row(i) for i in range(len(tab))]
        targets = set()
        for k in dataset.requests.of_participant(pid):
            rows = dataset.request_rows(int(k))
            if len(rows):
                targets.add(str(rows["target_id"][0]))
        tasks.append((objs, targets))
    if jobs == 1 or len(pids) < 2:
        res = [_participant_costs(o, t, config) for o, t in tasks]
    else:
        res = Parallel(n_jobs=jobs, backend="loky")(delayed(_participant_costs)(o, t, config) for o, t in tasks)
    return dict(zip(pids, res))


# ----------------------------------------------------------------------------- busy time

class BusyTime:
    """``busy_time(r, slot)`` for :func:`fusion.filter.replay.replay` of one participant's
    batch: the robot time of committing to the object in ``slot`` (the same for
    every request r of that scene)."""

    def __init__(self, busy_s: np.ndarray):
        self.busy_s = np.asarray(busy_s, dtype=float)

    def __call__(self, r: int, slot: int) -> float:
        return float(self.busy_s[slot])


def busy_time(costs: dict[str, PickCost], object_ids) -> BusyTime:
    """The BusyTime of a scene whose batch slots are ``object_ids``."""
    missing = [o for o in object_ids if o not in costs]
    if missing:
        raise KeyError(f"no pick cost for object(s) {missing}")
    return BusyTime(np.array([costs[o].busy_s for o in object_ids]))


class BusyTimeFor:
    """``busy_time_for(prepared, held)`` of :func:`fusion.evaluation.runner.run_folds`:
    the held-out participant's BusyTime.  Picklable (plain data), for joblib and dask."""

    def __init__(self, costs: dict[str, dict[str, PickCost]]):
        self.costs = costs

    def __call__(self, prepared, held: int) -> BusyTime:
        part = prepared.parts[held]
        if part.participant_id not in self.costs:
            raise KeyError(f"no pick costs for participant {part.participant_id!r}")
        return busy_time(self.costs[part.participant_id], list(part.object_ids))


# ----------------------------------------------------------------------------- per-request costs

def request_costs(result, object_ids, costs: dict[str, PickCost], onset=None) -> dict[str, np.ndarray]:
    """Per request of one participant's ReplayResult: attempts, wrong attempts, robot
    time and end-effector distance on wrong guesses, total robot time (every
    attempt's planning + motion, plus the execution of the right one), and the
    answer time of the final attempt (its t + planning + motion, from speech onset,
    if ``onset`` (R,) is given).  ``overlap`` counts voluntary attempts taken while
    the robot was still busy with the previous one (possible only without busy_time)."""
    R = len(result.n_attempts)
    a = result.attempts
    ids = list(object_ids)
    busy = np.array([costs[o].busy_s for o in ids])
    ee = np.array([costs[o].ee_path_length_m for o in ids])
    ex = np.array([costs[o].execution_s if costs[o].planned else 0.0 for o in ids])
    out = {k: np.zeros(R) for k in ("n_attempts", "n_wrong", "wrong_robot_time_s", "wrong_ee_m", "robot_time_s",
                                    "overlap")}
    out["answer_time_s"] = np.full(R, np.nan)
    prev_free = np.full(R, -np.inf)
    for r, t, s, vol, ok in zip(a["request"], a["t"], a["slot"], a["voluntary"], a["correct"]):
        out["n_attempts"][r] += 1
        out["robot_time_s"][r] += busy[s]
        if ok:
            out["robot_time_s"][r] += 0.0 if math.isnan(ex[s]) else ex[s]
        else:
            out["n_wrong"][r] += 1
            out["wrong_robot_time_s"][r] += busy[s]
            out["wrong_ee_m"][r] += ee[s]
        if vol and t < prev_free[r] - 1e-12:
            out["overlap"][r] += 1
        start = max(t, prev_free[r])
        prev_free[r] = start + busy[s]
        if onset is not None:
            out["answer_time_s"][r] = max(0.0, prev_free[r] - onset[r])
    return out


METRICS = (  # key, label, unit, format spec
    ("accuracy_multi", "accuracy (multi)", "%", ".1f"),
    ("accuracy_first", "accuracy (first)", "%", ".1f"),
    ("attempts", "attempts/request", "", ".2f"),
    ("decision_time_s", "decision time", "s", ".2f"),
    ("answer_time_s", "answer time", "s", ".2f"),
    ("wrong_robot_time_s", "robot time on wrong", "s", ".2f"),
    ("wrong_ee_m", "ee dist. on wrong", "m", ".3f"),
    ("robot_time_s", "robot time/request", "s", ".2f"),
    ("overlap", "overlapping attempts/request", "", ".3f"),
)


def participant_row(result, part, costs: dict[str, PickCost]) -> dict[str, float]:
    """One participant's means over their requests."""
    rc = request_costs(result, part.object_ids, costs, onset=part.onset)
    nan = lambda v: float(np.nanmean(v)) if np.isfinite(v).any() else math.nan  # noqa: E731
    return {
        "accuracy_multi": 100.0 * float(np.mean(result.multi_correct)),
        "accuracy_first": 100.0 * float(np.mean(result.first_correct)),
        "attempts": float(np.mean(rc["n_attempts"])),
        "decision_time_s": nan(result.multi_time),
        "answer_time_s": nan(rc["answer_time_s"]),
        "wrong_robot_time_s": float(np.mean(rc["wrong_robot_time_s"])),
        "wrong_ee_m": float(np.mean(rc["wrong_ee_m"])),
        "robot_time_s": float(np.mean(rc["robot_time_s"])),
        "overlap": float(np.mean(rc["overlap"])),
    }


def evaluate_with_robot(dataset, prepared, models=PAPER_MODELS, config: FilterConfig = FilterConfig(), jobs: int = 1, *,
                        robot: RobotCostConfig = RobotCostConfig(), seed: int = 0, costs=None,
                        progress: bool | None = None, plain_results=None, backend: str = "loky",
                        scheduler: str | None = None) -> dict:
    """Leave-one-participant-out evaluation with and without the robot's cost of guesses.

    Returns a JSON-ready dict: ``{"models", "threshold", "robot", "n_participants",
    "timing_s", "per_model": {model: {"plain": {metric: {"mean", "se"}},
    "with_robot": {...}}}, "per_participant": {model: {"plain": [row...], "with_robot": [...]}}}``
    with the metrics of METRICS (docs/demo.md).  ``costs`` (from
    :func:`participant_costs`) can be passed to reuse pick costs, and
    ``plain_results`` (``run_folds`` output without busy_time, run at
    ``config.threshold`` among others) to reuse the plain evaluation.
    ``backend``/``scheduler``: as :func:`fusion.evaluation.runner.run_folds`.
    """
    models = check_models(models)
    t0 = time.perf_counter()
    if costs is None:
        costs = participant_costs(dataset, prepared.participants, robot, jobs=jobs)
    t1 = time.perf_counter()
    runs = {}
    for name, busy in (("plain", None), ("with_robot", BusyTimeFor(costs))):
        if name == "plain" and plain_results is not None:
            res = plain_results
        else:
            res = run_folds(prepared, models, config, jobs=jobs, backend=backend, scheduler=scheduler, seed=seed,
                            progress=progress, busy_time_for=busy)
        runs[name] = by_threshold(res, config.threshold)
    t2 = time.perf_counter()
    parts = {p.participant_id: p for p in prepared.parts}
    per_model, per_participant = {}, {}
    for m in models:
        per_model[m], per_participant[m] = {}, {}
        for name, res in runs.items():
            rows = [dict(participant_id=pid, **participant_row(res[pid][m], parts[pid], costs[pid])) for pid in res]
            per_participant[m][name] = rows
            per_model[m][name] = {}
            for key, *_ in METRICS:
                mean, se = mean_se([r[key] for r in rows])
                per_model[m][name][key] = {"mean": mean, "se": se}
    return {
        "models": list(models),
        "threshold": config.threshold,
        "robot": asdict(robot),
        "n_participants": len(prepared.parts),
        "timing_s": {"pick_costs": t1 - t0, "folds": t2 - t1},
        "per_model": per_model,
        "per_participant": per_participant,
    }


def format_table(result: dict) -> str:
    """Per model, the plain evaluation next to the one with the robot's cost (mean ± SE over participants)."""
    models = result["models"]
    header = ["metric"] + [f"{m} {c}" for m in models for c in ("plain", "robot")]
    rows = []
    for key, label, unit, fmt in METRICS:
        cells = [f"{label} ({unit})" if unit else label]
        for m in models:
            for c in ("plain", "with_robot"):
                cell = result["per_model"][m][c][key]
                cells.append(plus_minus(cell["mean"], cell["se"], fmt, sign="±"))
        rows.append(cells)
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    fmt_row = lambda cells: "  ".join(c.ljust(w) if i == 0 else c.rjust(w)  # noqa: E731
                                      for i, (c, w) in enumerate(zip(cells, widths)))
    rc = result["robot"]
    lines = [f"Robot cost of guesses ({result['n_participants']} participants, threshold {result['threshold']:g}; "
             f"plain: wrong guesses are free; robot: each commit blocks new voluntary decisions for its planning "
             f"+ preview motion; planning time {'measured' if rc['planning_time_s'] is None else rc['planning_time_s']}"
             f"{', execution of the right pick included' if rc['execution'] else ''})",
             fmt_row(header), fmt_row(["-" * w for w in widths])]
    lines += [fmt_row(r) for r in rows]
    return "\n".join(lines) + "\n"


def plot_robot_costs(result: dict, path) -> Path:
    """Bars per model: robot time on wrong guesses, total robot time per request, and
    multiple-attempt accuracy, plain vs with the robot's cost (error bars: SE)."""
    # matplotlib deferred on purpose: heavy to import, and only plots need it.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    models = result["models"]
    panels = (("wrong_robot_time_s", "robot time on wrong guesses (s/request)"),
              ("robot_time_s", "total robot time (s/request)"),
              ("accuracy_multi", "accuracy, multiple attempts (%)"))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.6))
    x = np.arange(len(models))
    w = 0.38
    for ax, (key, title) in zip(axes, panels):
        for j, (c, label, colour) in enumerate((("plain", "plain (guesses free)", "#9aa5b1"),
                                                ("with_robot", "with robot cost", "#1f77b4"))):
            vals = [result["per_model"][m][c][key] for m in models]
            mean = [v["mean"] for v in vals]
            se = [v["se"] if is_finite(v["se"]) else 0.0 for v in vals]
            ax.bar(x + (j - 0.5) * w, mean, w, yerr=se, capsize=3, label=label, color=colour)
        ax.set_xticks(x, [m.upper() for m in models])
        ax.set_title(title, fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"what guesses cost the robot ({result['n_participants']} participants)", fontsize=11)
    fig.tight_layout()
    path = Path(path)
    with atomic.replacing(path) as tmp:  # a reader finds the whole PNG or the old one
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return path
