"""The robot of the live loop when nothing is rendered: what committing to each
block of a scene costs, planned once.

Every commit plans the pick from the home configuration (previews are virtual,
and after a handover the arm returns home), and ``plan_pick`` from home is
deterministic for a seed, so a pick is planned once per (scene, object, seed)
and its cost reused by every request, model and threshold.  The costs are kept
on disk under the mrfetch cache (``$MRFETCH_CACHE/pick-costs``), keyed on the
scene, the seed and the planner's source, so a second run plans nothing and
replays the same planning times (which makes runs reproducible: the planning
time is the one measured when the pick was first planned, unless
``planning_time_s`` fixes it).

The handover is costed with :func:`planner.execution_time_s`: the simulated time
:func:`planner.execute` takes for the pick, the carry and the release, computed
from the same trajectories without stepping physics (tested equal to a physical
run in tests/planner), which is what lets 1800 live requests run in a minute.
"""
from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import asdict, replace
from pathlib import Path

import planner
import robot_assets
from demo.default_data import cache_dir
from demo.loop.robot_cost import PickCost
from demo.loop.session import SessionConfig, SessionRobot, source_hash, top_beliefs
from fusion.data import atomic
from planner import PlanningError, World, execution_time_s, plan_pick
from planner import preview as pv

CACHE_FOLDER = "pick-costs"


def _yaw(obj) -> float:
    yaw = obj.get("yaw")
    return 0.0 if yaw is None or yaw == "" or yaw != yaw else round(float(yaw), 9)


def scene_key(objects, seed: int) -> str:
    """What a scene's pick costs depend on: the blocks (ids, poses, kinds), the
    planner seed and the planner's and the assets' source."""
    blocks = sorted((str(o["object_id"]), *(round(float(o[k]), 9) for k in ("x", "y", "z")), _yaw(o),
                     str(o["colour"]), str(o["shape"]), str(o["size"])) for o in objects)
    text = json.dumps({"blocks": blocks, "seed": int(seed), "code": source_hash(planner, robot_assets)})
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
        self.path = cache_dir() / CACHE_FOLDER / f"{scene_key(self.objects, seed)}.json" if cache else None
        self._costs: dict[str, PickCost] = self._read()
        self._dirty = False
        self._world: World | None = None
        self._plans: dict = {}
        self.planned_ = 0  # picks planned by this object (not found in the cache)

    def _read(self) -> dict[str, PickCost]:
        if self.path is None or not self.path.is_file():
            return {}
        try:
            return {k: PickCost(**v) for k, v in json.loads(self.path.read_text(encoding="utf-8")).items()}
        except (OSError, ValueError, TypeError):  # a damaged file: plan again (and overwrite it)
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
            # atomic: another run never reads half a file
            atomic.write_text(self.path, json.dumps({k: asdict(v) for k, v in self._costs.items()}, sort_keys=True))
            self._dirty = False

    def __enter__(self) -> ScenePicks:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class CostedRobot:
    """The live loop's robot without renders: commits are costed by :class:`ScenePicks`,
    the handover by its execution time."""

    def __init__(self, picks: ScenePicks):
        self.picks = picks

    def cost(self, oid: str) -> PickCost:
        return self.picks.cost(oid)

    def on_commit(self, preview, row, filt, target_id: str, stem: str) -> dict:
        return {}

    def handover(self, preview, row, filt, target_id: str, stem: str) -> dict:
        ex = self.picks.execution_s(preview.object_id)
        return {"success": math.isfinite(ex), "execution_s": ex}


class RenderingRobot:
    """The live loop's robot with the mixed-reality previews of the replayed demo
    (demo/loop/session.py's :class:`~demo.loop.session.SessionRobot`): every commit is
    planned and rendered into ``out``; a confirmed pick gets a clip (``config.clip``)
    and is executed in physics (``config.execute``; otherwise costed by its execution
    time).  The loop's timeline takes the commit's cost from ``picks`` (the same
    deterministic plan)."""

    def __init__(self, picks: ScenePicks, out, config: SessionConfig, threshold: float):
        self.picks, self.config = picks, config
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self._world = World(picks.objects)
        self._stage = pv.PreviewStage(self._world, config.renderer)
        self.session = SessionRobot(self._world, self._stage, self.out, config, threshold)
        self._shown: dict[str, tuple] = {}
        self.clips = 0

    def cost(self, oid: str) -> PickCost:
        return self.picks.cost(oid)

    def on_commit(self, preview, row, filt, target_id: str, stem: str) -> dict:
        beliefs = top_beliefs(filt.object_ids_, filt.belief)
        plan, _, files = self.session.attempt(stem, preview.object_id, target_id, row, beliefs)
        self._shown[preview.object_id] = (plan, row, beliefs)
        return files

    def handover(self, preview, row, filt, target_id: str, stem: str) -> dict:
        plan, shown_row, beliefs = self._shown.get(preview.object_id, (None, row, {}))
        if plan is None:
            return {"success": False, "execution_s": math.nan}
        out = {"clip": ""}
        cfg = self.config
        if cfg.clip == "all" or (cfg.clip == "first" and self.clips == 0):
            out["clip"] = self.session.clip(stem, plan, target_id, shown_row, beliefs)
            self.clips += 1
        if cfg.execute:
            execution, home = self.session.pick(plan)
            out.update(success=bool(execution["success"]), execution_s=float(execution["sim_time_s"]),
                       execution=execution, return_home=home)
        else:
            ex = self.picks.execution_s(preview.object_id)
            out.update(success=math.isfinite(ex), execution_s=ex)
        return out

    def close(self) -> None:
        self._stage.close()
        self._world.close()


class RenderingRobotFactory:
    """``robot_for(picks, model)`` of :func:`demo.loop.interactive_session.run_person`:
    a :class:`RenderingRobot` writing into ``out/MODEL`` (``out`` itself unless
    ``per_model``); picklable, for joblib."""

    def __init__(self, out, threshold: float, seed: int = 0, config: SessionConfig | None = None,
                 per_model: bool = True):
        self.out = Path(out)
        self.threshold = threshold
        self.config = config or SessionConfig(seed=seed, overview=False, clip="none", execute=False)
        self.per_model = per_model

    def __call__(self, picks: ScenePicks, model: str) -> RenderingRobot:
        return RenderingRobot(picks, self.out / model if self.per_model else self.out, self.config, self.threshold)
