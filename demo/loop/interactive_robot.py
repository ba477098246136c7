"""The loop's robot (:class:`Robot`): a commit is costed by the scene's picks
(:class:`demo.loop.robot_cost.ScenePicks`: planned once from home, cached), and may be
rendered as the mixed-reality preview; a confirmed pick gets a clip and is executed in
physics, or is costed by its execution time (:func:`planner.execution_time_s`)."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from demo.loop.robot_cost import PickCost, ScenePicks
from fusion.data import atomic
from fusion.data.head_pose import head_pose_from_row
from planner import PlanningError, World, execute, panda, plan_home, plan_pick
from planner import preview as pv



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
