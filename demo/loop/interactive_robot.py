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
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

import planner
import robot_assets
from demo.cache import entry, read_json, source_hash, write_json
from demo.loop.robot_cost import PickCost
from fusion.data import atomic
from fusion.data.head_pose import head_pose_from_row
from planner import PlanningError, World, execute, execution_time_s, panda, plan_home, plan_pick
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
    # Named as before demo/cache.py (its own JSON, 20 digits), so that the pick costs and
    # planning times measured then stay valid and the figures made with them reproduce.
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


@dataclass(frozen=True)
class RenderConfig:
    """What the robot renders and does with a confirmed pick (:class:`Robot`).

    size : image size (width, height) of the previews and the clip.
    overview : also render an overview PNG (the wizard's view) per preview.
    clip : "first" (a clip of the first confirmed pick), "all" (one per confirmed pick) or "none".
    clip_frames : frames per clip.
    execute : run confirmed picks in physics (otherwise their execution is costed).
    renderer : "tiny", "egl" or "auto" (planner.preview).
    n_ghosts : ghost arms drawn along the planned path in a preview.
    """

    size: tuple[int, int] = (640, 480)
    overview: bool = True
    clip: str = "first"
    clip_frames: int = 30
    execute: bool = True
    renderer: str = "tiny"
    n_ghosts: int = 4

    def __post_init__(self):
        if self.clip not in CLIPS:
            raise ValueError(f"RenderConfig.clip must be one of {CLIPS}, got {self.clip!r}")
        if self.clip_frames < 1:
            raise ValueError(f"RenderConfig.clip_frames must be >= 1, got {self.clip_frames!r}")


CLIPS = ("first", "all", "none")  # which confirmed picks get a clip
# interact --renders: first-person previews only, nothing executed
PREVIEWS_ONLY = RenderConfig(overview=False, clip="none", execute=False)


def top_beliefs(ids, b, n: int = 5) -> dict:
    """The ``n`` highest beliefs, {object_id: belief} (zeros left out)."""
    order = np.argsort(-b, kind="stable")[:n]
    return {ids[i]: float(b[i]) for i in order if b[i] > 0}


class Robot:
    """The loop's robot.  A commit is costed by ``picks`` (:class:`ScenePicks`: the
    timeline's planning time and motion).  With ``out`` every commit is also planned
    and rendered there (first-person and overview previews, the plan as npz), a
    confirmed pick gets a clip (``config.clip``) and is executed in physics
    (``config.execute``); otherwise nothing is rendered and a handover is costed by
    its execution time.  ``threshold`` is marked on the previews' belief bars."""

    def __init__(self, picks: ScenePicks, out=None, config: RenderConfig = RenderConfig(),
                 threshold: float | None = None):
        self.picks, self.config, self.threshold = picks, config, threshold
        self.out = None if out is None else Path(out)
        self._world = self._stage = None
        if self.out is not None:
            self.out.mkdir(parents=True, exist_ok=True)
            self._world = World(picks.objects)
            self._stage = pv.PreviewStage(self._world, config.renderer)
        self._shown: dict[str, tuple] = {}
        self.clips = 0

    def cost(self, oid: str) -> PickCost:
        return self.picks.cost(oid)

    def on_commit(self, preview, row, filt, target_id: str, stem: str) -> dict:
        """Renders the commit's previews (with ``out``); returns the files written."""
        beliefs = top_beliefs(filt.object_ids_, filt.belief)
        preview.beliefs = beliefs
        if self.out is None:
            return {}
        cfg, oid = self.config, preview.object_id
        try:
            plan = plan_pick(self._world, oid, seed=self.picks.seed)
        except PlanningError:
            plan = None
        self._shown[oid] = (plan, row, beliefs)
        common = dict(guess_id=oid, target_id=target_id, plan=plan, beliefs=beliefs,
                      speech_text=str(row.get("speech_text") or ""), head_pose=head_pose_from_row(row),
                      size=cfg.size, threshold=self.threshold, n_ghosts=cfg.n_ghosts)
        files = {"preview_png": str(pv.save_png(self.out / f"{stem}_first_person.png",
                                                pv.render_preview(self._stage, camera="first_person", **common)))}
        if cfg.overview:
            files["overview_png"] = str(pv.save_png(self.out / f"{stem}_overview.png",
                                                    pv.render_preview(self._stage, camera="overview", **common)))
        files["planner"] = plan.planner if plan is not None else ""
        if plan is not None:
            npz = self.out / f"{stem}_plan.npz"
            with atomic.replacing(npz) as tmp:
                np.savez_compressed(tmp, waypoints=plan.waypoints, times=plan.times, ee_path=plan.ee_path)
            files["plan_npz"] = str(npz)
        return files

    def handover(self, preview, row, filt, target_id: str, stem: str) -> dict:
        """The confirmed pick: {"success", "execution_s"}, with a clip and the physical
        execution's fields ("execution", "return_home") where rendered and executed."""
        if self.out is None or not self.config.execute:
            ex = self.picks.execution_s(preview.object_id)
            out = {"success": math.isfinite(ex), "execution_s": ex}
        else:
            out = {}
        plan, shown_row, beliefs = self._shown.get(preview.object_id, (None, row, {}))
        if self.out is None:
            return out
        if plan is None:
            return {"success": False, "execution_s": math.nan}
        cfg = self.config
        if cfg.clip == "all" or (cfg.clip == "first" and self.clips == 0):
            out["clip"] = str(pv.render_clip(self._stage, plan, self.out / f"{stem}_clip.mp4",
                                             frames=cfg.clip_frames, camera="overview",
                                             head_pose=head_pose_from_row(shown_row), size=cfg.size,
                                             guess_id=plan.object_id, target_id=target_id, beliefs=beliefs,
                                             speech_text=str(shown_row.get("speech_text") or ""),
                                             threshold=self.threshold))
            self.clips += 1
        if cfg.execute:
            execution, home = self._pick(plan)
            out.update(success=bool(execution["success"]), execution_s=float(execution["sim_time_s"]),
                       execution=execution, return_home=home)
        return out

    def _pick(self, plan) -> tuple[dict, dict]:
        """Executes a pick in physics, then puts the blocks back and the arm home."""
        world, seed = self._world, self.picks.seed
        res = execute(world, plan, seed=seed)
        try:
            h = plan_home(world, world.arm_configuration(), seed=seed)
            home = {k: h[k] for k in ("planner", "planning_time_s", "duration_s", "joint_path_length_rad",
                                      "ee_path_length_m")}
        except PlanningError as exc:  # reported; the arm is put home regardless (a reset, as between trials)
            home = {"error": str(exc)}
        world.reset_objects()
        world.set_arm(world.home, fingers=panda.FINGER_OPEN)
        return asdict(res), home

    def close(self) -> None:
        if self._stage is not None:
            self._stage.close()
            self._world.close()
            self._stage = self._world = None


class RobotFactory:
    """``robot_for(picks, model)`` of :func:`demo.loop.interactive_session.run_person`:
    a :class:`Robot` rendering into ``out/MODEL`` (``out`` itself unless
    ``per_model``); picklable, for joblib."""

    def __init__(self, out, threshold: float | None = None, config: RenderConfig = PREVIEWS_ONLY,
                 per_model: bool = True):
        self.out = Path(out)
        self.threshold = threshold
        self.config = config
        self.per_model = per_model

    def __call__(self, picks: ScenePicks, model: str) -> Robot:
        return Robot(picks, self.out / model if self.per_model else self.out, self.config, self.threshold)
