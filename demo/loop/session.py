"""The closed loop of the study, replayed: the filter commits, the robot plans the
pick and shows it in mixed reality, the participant answers.

A participant's recorded requests are walked row by row in simulated time
(docs/demo.md).  After each row the filter may commit (voluntary decision,
belief >= threshold); at the last row of a request it is forced to.  At a commit
at time t the robot plans the pick of the guessed block (``plan_pick`` from home)
and renders the preview (the virtual robot plays the motion); the participant
answers at the end of the preview, t + planning time + motion duration, with the
recording's target as the truth.

- Right: the pick is executed in physics (``planner.execute``), the block handed
  over; the blocks are then put back and the arm returns home for the next request.
- Wrong: the object is excluded *at the commit* (exactly as the batched replay of
  the evaluation, fusion/filter/replay.py, does) and rows keep being fused while the
  preview plays; no new voluntary decision before the answer.  docs/demo.md says
  why the exclusion is applied at the commit.

When a request ends (its recording is over: the target is known), the online
adaptation learns from it (``LiveTemporalScorer.resolve``), as the evaluation's
BF+TP+OA does; the rows after a right guess are still fed to the filter (without
decisions) so that the adaptation sees the same events as the evaluation.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import pickle
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from joblib import Parallel, delayed
from threadpoolctl import threadpool_limits

import fusion
from demo.default_data import cache_dir
from fusion.config import LANGUAGE_MODELS, FilterConfig, check_models
from fusion.data import atomic
from fusion.data.head_pose import head_pose_from_row
from fusion.data.schema import row_flag
from fusion.evaluation.folds import prepare
from fusion.filter.belief_filter import BeliefFilter
from fusion.filter.bf_model import BFModel
from fusion.filter.calibration import Calibration, CalibrationConfig
from fusion.filter.prepare import speech_onsets
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary
from fusion.temporal.live_scorer import LiveTemporalScorer
from fusion.temporal.tp_model import TPModel
from planner import PlanningError, World, execute, panda, plan_home, plan_pick
from planner import preview as pv

CLIPS = ("first", "all", "none")  # which right picks get a clip
# handed_over: right guess, picked and handed over; pick_failed: right guess but
# no plan or the physical pick failed; unresolved: no guess was right.
OUTCOMES = ("handed_over", "pick_failed", "unresolved")


@dataclass(frozen=True)
class SessionConfig:
    """Settings of :func:`run_session`.

    seed : seed of the planner (``plan_pick``, ``execute``, ``plan_home``).
    threshold : voluntary decision threshold; None: the filter's ``config.threshold``.
    planning_time_s : robot time counted for planning a pick; None (default): the
        measured wall time of ``plan_pick``.  A number makes the simulated timeline
        independent of the machine's speed.
    size : image size (width, height) of the previews and the clip.
    overview : also render an overview PNG (the wizard's view) per attempt.
    clip : "first" (a clip of the first right pick), "all" (one per right pick) or "none".
    clip_frames : frames per clip.
    execute : run right picks in physics (otherwise they are only planned and shown).
    renderer : "tiny", "egl" or "auto" (planner.preview).
    n_ghosts : ghost arms drawn along the planned path in a preview.
    """

    seed: int = 0
    threshold: float | None = None
    planning_time_s: float | None = None
    size: tuple[int, int] = (640, 480)
    overview: bool = True
    clip: str = "first"
    clip_frames: int = 30
    execute: bool = True
    renderer: str = "tiny"
    n_ghosts: int = 4

    def __post_init__(self):
        if self.clip not in CLIPS:
            raise ValueError(f"SessionConfig.clip must be one of {CLIPS}, got {self.clip!r}")
        if self.threshold is not None and not 0.0 < self.threshold <= 1.0:
            raise ValueError(f"SessionConfig.threshold must be in (0, 1], got {self.threshold!r}")
        if self.planning_time_s is not None and not self.planning_time_s >= 0.0:
            raise ValueError(f"SessionConfig.planning_time_s must be >= 0, got {self.planning_time_s!r}")
        if self.clip_frames < 1:
            raise ValueError(f"SessionConfig.clip_frames must be >= 1, got {self.clip_frames!r}")
        if self.seed < 0:
            raise ValueError(f"SessionConfig.seed must be >= 0, got {self.seed!r}")


@dataclass
class Attempt:
    """One guess: when (request time ``t``, row index ``row``), what, how sure, how
    it went, and what the robot spent on it.

    robot_start_t is when the robot began planning (later than ``t`` only for a
    forced guess while a preview was still playing); answer_t = robot_start_t +
    planning_time_s + duration_s is when the participant answered.
    """

    object_id: str
    t: float
    row: int
    belief: float
    voluntary: bool
    correct: bool
    planning_time_s: float
    duration_s: float
    joint_path_length_rad: float
    ee_path_length_m: float
    preview_png: str
    overview_png: str = ""
    plan_npz: str = ""
    plan_error: str = ""
    planner: str = ""
    decision_time_s: float = 0.0  # from speech onset, clipped at 0
    robot_start_t: float = 0.0
    answer_t: float = 0.0
    beliefs: dict = field(default_factory=dict)  # the top beliefs at the commit
    said: str = ""  # what the person said after the preview (live sessions: mrfetch demo --interactive)

    @property
    def robot_time_s(self) -> float:
        return self.planning_time_s + self.duration_s


@dataclass
class RequestResult:
    participant_id: str
    request_id: int
    target_id: str
    outcome: str
    attempts: list[Attempt]
    onset_s: float
    end_t: float  # t of the request's last row
    execution: dict | None = None  # planner.ExecutionResult fields of the right pick
    return_home: dict | None = None  # plan_home cost after the handover
    clip: str = ""
    wall_s: float = 0.0

    @property
    def n_wrong(self) -> int:
        return sum(not a.correct for a in self.attempts)

    @property
    def resolved(self) -> bool:
        return any(a.correct for a in self.attempts)

    @property
    def execution_s(self) -> float:
        return float(self.execution["sim_time_s"]) if self.execution else 0.0

    @property
    def robot_time_s(self) -> float:
        """Planning + preview motion of every attempt, plus the physical pick and handover."""
        return sum(a.robot_time_s for a in self.attempts) + self.execution_s

    @property
    def wrong_robot_time_s(self) -> float:
        return sum(a.robot_time_s for a in self.attempts if not a.correct)

    @property
    def wrong_ee_path_length_m(self) -> float:
        return sum(a.ee_path_length_m for a in self.attempts if not a.correct)

    def to_dict(self) -> dict:
        d = {
            "participant_id": self.participant_id,
            "request_id": int(self.request_id),
            "target_id": self.target_id,
            "outcome": self.outcome,
            "attempts": [asdict(a) for a in self.attempts],
            "n_attempts": len(self.attempts),
            "n_wrong": self.n_wrong,
            "onset_s": self.onset_s,
            "end_t": self.end_t,
            "decision_time_s": self.attempts[-1].decision_time_s if self.attempts else None,
            "robot_time_s": self.robot_time_s,
            "wrong_robot_time_s": self.wrong_robot_time_s,
            "wrong_ee_path_length_m": self.wrong_ee_path_length_m,
            "execution_s": self.execution_s,
            "execution": self.execution,
            "return_home": self.return_home,
            "clip": self.clip,
            "wall_s": self.wall_s,
        }
        return d


@dataclass
class SessionResult:
    participant_id: str
    model: str
    requests: list[RequestResult]
    out: Path
    config: SessionConfig
    meta: dict = field(default_factory=dict)

    @property
    def clips(self) -> list[str]:
        return [r.clip for r in self.requests if r.clip]


# ----------------------------------------------------------------------------- models

def fit_filter(dataset, participant_id: str, model: str = "bf+tp+oa", *, config: FilterConfig = FilterConfig(),
               calibration_config: CalibrationConfig = CalibrationConfig(), seed: int = 0, cache: bool = False,
               progress: Callable[[str], None] | None = None, vocabulary: Vocabulary = DEFAULT_VOCABULARY):
    """The live filter of ``model`` for ``participant_id``, fitted leave-one-participant-out.

    Everything learned (the spatial spreads, the speech model, the temporal priors)
    is fitted on the dataset's *other* participants, as the evaluation's fold for
    that person; the person's own calibration data map their head and hands.
    ``seed`` is the TPModel's random_state (as ``mrfetch evaluate --seed``); ``vocabulary``
    classifies the words, in the training data and live (as ``--vocabulary``).
    With ``cache`` the fitted model is kept on disk under the mrfetch cache folder
    (``$MRFETCH_CACHE``) and reused for a dataset read from a folder (docs/demo.md).
    Returns a :class:`fusion.filter.belief_filter.BeliefFilter` (its ``temporal`` is the
    live temporal scorer for BF+TP, BF+TP+OA and BF+TP+OA*; BF+TP+OA* chooses its
    adaptation by leave-one-participant-out over the other participants, one more
    fit each).
    """
    check_models(model)
    pids = list(dataset.participants)
    if participant_id not in pids:
        raise ValueError(f"no participant {participant_id!r} in the dataset; participants: {', '.join(pids)}")
    if len(pids) < 2:
        raise ValueError("leave-one-participant-out needs at least two participants in the dataset")
    fitted = fit_models(dataset, model_kind(model), exclude=participant_id, config=config,
                        calibration_config=calibration_config, seed=seed, cache=cache, progress=progress,
                        vocabulary=vocabulary)
    objs = _objects(dataset, participant_id)
    calibration = Calibration(calibration_config).fit(dataset.calibration_of(participant_id), participant_id)
    return live_filter(objs, fitted, calibration, model, config, vocabulary=vocabulary)


# What each model needs fitted (fit_models' kinds): BF's spreads and speech model, the
# temporal priors, or the temporal priors with BF+TP+OA*'s adaptation chosen as well.
MODEL_KINDS = {"bf": "bf", "bf+tp": "tp", "bf+tp+oa": "tp", "bf+tp+oa*": "tp-chosen", "bf+tp+sl": "tp"}


def model_kind(model: str) -> str:
    """The kind of :func:`fit_models` that ``model`` needs."""
    check_models(model)
    return MODEL_KINDS[model]


def live_filter(objects: list[dict], fitted, calibration: Calibration, model: str,
                config: FilterConfig = FilterConfig(), *,
                vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> BeliefFilter:
    """The live filter of ``model`` on one scene: ``fitted`` is a BFModel (model "bf")
    or a TPModel (fit_models; for BF+TP+OA* one whose adaptation was chosen),
    ``calibration`` the person's fitted Calibration; ``vocabulary`` classifies the words
    (the one the models were fitted with)."""
    check_models(model)
    if model == "bf":
        bf = fitted.bf_ if isinstance(fitted, TPModel) else fitted
        return BeliefFilter(objects, bf, calibration, config, vocabulary=vocabulary)
    adapt, adaptation = fitted.adaptation_of(model)  # BF+TP+OA*: fit_models kind 'tp-chosen'
    temporal = LiveTemporalScorer(fitted, objects, adapt=adapt, adaptation=adaptation, vocabulary=vocabulary)
    return BeliefFilter(objects, fitted.bf_, calibration, config, temporal=temporal, vocabulary=vocabulary,
                        language=model in LANGUAGE_MODELS)


# fit_models calibrates on every core: each participant's calibration is their own,
# so the fitted model does not depend on the number of workers.
PREPARE_JOBS = -1


def fit_models(dataset, kind: str, *, exclude: str | None = None, config: FilterConfig = FilterConfig(),
               calibration_config: CalibrationConfig = CalibrationConfig(), seed: int = 0, cache: bool = False,
               progress: Callable[[str], None] | None = None, vocabulary: Vocabulary = DEFAULT_VOCABULARY):
    """What the live filter learns (the spatial spreads, the speech model and, for
    kind "tp", the temporal priors; "tp-chosen": with BF+TP+OA*'s adaptation chosen),
    fitted on every participant of ``dataset`` but ``exclude`` (None: all of them): a
    BFModel (kind "bf") or a TPModel. ``seed`` is the TPModel's random_state;
    ``vocabulary`` classifies the training words; ``cache`` as :func:`fit_filter`.  One
    fold of :func:`fit_folds`, the participants calibrated on every core."""
    return fit_folds(dataset, kind, [exclude], config=config, calibration_config=calibration_config, seed=seed,
                     cache=cache, progress=progress, vocabulary=vocabulary, jobs=PREPARE_JOBS)[exclude]


def fit_folds(dataset, kind: str, held_out, *, config: FilterConfig = FilterConfig(),
              calibration_config: CalibrationConfig = CalibrationConfig(), seed: int = 0, cache: bool = False,
              progress: Callable[[str], None] | None = None, vocabulary: Vocabulary = DEFAULT_VOCABULARY,
              jobs: int = 1) -> dict:
    """{pid: fitted} for each ``pid`` of ``held_out``: :func:`fit_models` with
    ``exclude=pid`` (a pid that is not a participant of ``dataset``, or None: all of
    them), for many folds at once.  The folds share their work as the evaluation's
    do: the study is prepared once (fusion.evaluation.folds.prepare), each fold is
    fitted on the study's statistics less its participant's, and capped GMM fits are
    shared; ``jobs`` folds in parallel (joblib).  Each fold is cached as fit_models
    caches it."""
    if kind not in set(MODEL_KINDS.values()):
        raise ValueError(f"kind must be one of {', '.join(sorted(set(MODEL_KINDS.values())))}, got {kind!r}")
    say = progress or (lambda s: None)
    members = set(dataset.participants)
    folds = list(dict.fromkeys(p if p in members else None for p in held_out))
    out, todo, paths = {}, [], {}
    for pid in folds:
        paths[pid] = _cache_path(dataset, pid, kind, config, calibration_config, seed, vocabulary) if cache else None
        fitted = _load(paths[pid])
        if fitted is None:
            todo.append(pid)
        else:
            out[pid] = fitted
    if out:
        say(f"{len(out)} of {len(folds)} fits loaded from the cache")
    if todo:
        t0 = time.perf_counter()
        prepared = prepare(dataset, config, calibration_config, jobs=jobs, vocabulary=vocabulary)
        say(f"calibrated {len(prepared.parts)} participants in {time.perf_counter() - t0:.1f} s")
        t1 = time.perf_counter()
        index = {pid: i for i, pid in enumerate(prepared.participants)}
        held = [index.get(pid, -1) if pid is not None else -1 for pid in todo]
        n = 1 if jobs == 1 else min(len(todo), jobs if jobs > 0 else (os.cpu_count() or 1))
        chunks = [held[i::n] for i in range(n)]
        if n == 1:
            done = [_fit_fold_chunk(prepared, chunks[0], kind, config, seed)]
        else:
            done = Parallel(n_jobs=n, backend="loky")(delayed(_fit_fold_chunk)(prepared, c, kind, config, seed)
                                                      for c in chunks)
        fitted_by_index = {i: f for chunk in done for i, f in chunk.items()}
        for pid, i in zip(todo, held):
            out[pid] = fitted_by_index[i]
            _store(paths[pid], out[pid])
        say(f"fitted {len(todo)} folds in {time.perf_counter() - t1:.1f} s (jobs={jobs})")
    return {pid: out[pid if pid in members else None] for pid in held_out}


def _fit_fold_chunk(prepared, held: list[int], kind: str, config: FilterConfig, seed: int) -> dict:
    """{held index: fitted} for the folds ``held`` (-1: no one held out)."""
    out = {}
    with threadpool_limits(limits=1, user_api="blas"):  # the same results in every process
        for i in held:
            others = [j for j in range(len(prepared.parts)) if j != i]
            if kind == "bf":
                out[i] = BFModel(config).fit_statistics(prepared.bf_statistics(config), i if i >= 0 else None)
                continue
            tp = TPModel(config, random_state=seed).fit_statistics(
                prepared.bf_statistics(config), prepared.timing_statistics(), i if i >= 0 else None,
                prepared.gmm_fits())
            if kind == "tp-chosen":
                tp.select_adaptation([prepared.parts[j] for j in others], [prepared.feats[j] for j in others])
            out[i] = tp
    return out


# A fitted model is reused only for the same dataset files, participant, model
# kind, seed and configuration, and the same fusion source code: any change to
# one of them is a different file name, so a stale model is never loaded.

def source_hash(*packages) -> str:
    """A fingerprint of the Python sources of ``packages`` (imported package
    modules): what a cached result computed by that code is keyed on."""
    h = hashlib.sha256()
    for package in packages:
        root = Path(package.__file__).parent
        for f in sorted(root.rglob("*.py")):
            h.update(f"{package.__name__}/{f.relative_to(root)}".encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _code_hash() -> str:
    return source_hash(fusion)


def fitted_key(dataset, **settings) -> str | None:
    """A key for something fitted on ``dataset`` with ``settings`` by the fusion code:
    the dataset's folder and files (name, size, mtime), the settings and the fusion
    source (:func:`source_hash`); None for an in-memory dataset (no identity to key on)."""
    folder = Path(dataset.source) if dataset.source else None
    if folder is None or not folder.is_dir():
        return None
    files = [(f.name, f.stat().st_size, f.stat().st_mtime_ns) for f in sorted(folder.iterdir()) if f.is_file()]
    key = json.dumps({"folder": str(folder.resolve()), "files": files, **settings, "code": _code_hash()},
                     sort_keys=True, default=str)
    return hashlib.sha256(key.encode()).hexdigest()[:16]


def _cache_path(dataset, pid, kind, config, calibration_config, seed, vocabulary) -> Path | None:
    key = fitted_key(dataset, pid=pid, kind=kind, seed=seed, config=asdict(config),
                     calibration=asdict(calibration_config), vocabulary=vocabulary.fingerprint())
    return None if key is None else cache_dir() / "demo-models" / f"{pid or 'all'}-{kind}-{key}.pkl"


def _load(path: Path | None):
    if path is None or not path.is_file():
        return None
    try:
        with path.open("rb") as fh:
            return pickle.load(fh)
    except Exception as exc:  # a damaged or incompatible file: refit (and overwrite it)
        warnings.warn(f"ignoring the cached model {path} ({exc}); refitting", UserWarning, stacklevel=3)
        return None


def _store(path: Path | None, fitted) -> None:
    if path is None:
        return
    atomic.remove_temporaries(path)  # what a writer killed mid-write left
    # Written beside, then renamed: a reader never sees half a file.  Two processes
    # storing the same model write the same bytes; the last rename wins.
    atomic.write_bytes(path, pickle.dumps(fitted, protocol=pickle.HIGHEST_PROTOCOL))


def _objects(dataset, pid: str) -> list[dict]:
    tab = dataset.objects_of(pid)
    return [tab.row(i) for i in range(len(tab))]


# ----------------------------------------------------------------------------- requests

def select_requests(dataset, participant_id: str, requests=3) -> list[int]:
    """Dataset request indices of ``participant_id``: the first ``requests`` (int),
    the given request ids (a sequence), or all of them (None), in the order performed."""
    idx = [int(k) for k in dataset.requests.of_participant(participant_id)]
    if not idx:
        raise ValueError(f"participant {participant_id!r} has no requests")
    if requests is None:
        return idx
    if isinstance(requests, (int, np.integer)):
        if requests < 1:
            raise ValueError(f"requests must be >= 1, got {requests}")
        return idx[: int(requests)]
    by_id = {int(dataset.requests.request_id[k]): k for k in idx}
    missing = [r for r in requests if int(r) not in by_id]
    if missing:
        raise ValueError(f"participant {participant_id!r} has no request(s) {missing}; requests: {sorted(by_id)}")
    return [by_id[int(r)] for r in requests]


def _onset(rows: list[dict]) -> float:
    """Speech onset (first rising edge of ``speaking``), as fusion.filter.prepare.speech_onsets."""
    t = np.array([float(r["t"]) for r in rows])
    speaking = np.array([row_flag(r.get("speaking")) for r in rows])
    return float(speech_onsets(speaking, t, np.array([0, len(rows)]))[0])


# ----------------------------------------------------------------------------- session

class SessionRobot:
    """The robot side of a session: one world for the scene, plans, previews, picks."""

    def __init__(self, world, stage, out: Path, config: SessionConfig, threshold: float):
        self.world, self.stage, self.out, self.config = world, stage, out, config
        self.threshold = threshold  # the decisions', marked on the previews' belief bars

    def attempt(self, stem: str, oid: str, target: str, row: dict, beliefs: dict):
        """Plans the pick of ``oid`` from home and renders its preview; returns
        (plan or None, planning time, cost dict, files dict)."""
        cfg, world = self.config, self.world
        t0 = time.perf_counter()
        plan, error = None, ""
        try:
            plan = plan_pick(world, oid, seed=cfg.seed)
        except PlanningError as exc:
            error = str(exc)
        measured = plan.planning_time_s if plan is not None else time.perf_counter() - t0
        planning = measured if cfg.planning_time_s is None else cfg.planning_time_s
        cost = {
            "planning_time_s": float(planning),
            "duration_s": float(plan.duration_s) if plan is not None else 0.0,
            "joint_path_length_rad": float(plan.joint_path_length_rad) if plan is not None else 0.0,
            "ee_path_length_m": float(plan.ee_path_length_m) if plan is not None else 0.0,
            "plan_error": error,
            "planner": plan.planner if plan is not None else "",
        }
        head = head_pose_from_row(row)
        common = dict(guess_id=oid, target_id=target, plan=plan, beliefs=beliefs,
                      speech_text=str(row.get("speech_text") or ""), head_pose=head, size=cfg.size,
                      threshold=self.threshold, n_ghosts=cfg.n_ghosts)
        files = {"preview_png": str(pv.save_png(self.out / f"{stem}_first_person.png",
                                                pv.render_preview(self.stage, camera="first_person", **common)))}
        if cfg.overview:
            files["overview_png"] = str(pv.save_png(self.out / f"{stem}_overview.png",
                                                    pv.render_preview(self.stage, camera="overview", **common)))
        if plan is not None:
            npz = self.out / f"{stem}_plan.npz"
            with atomic.replacing(npz) as tmp:
                np.savez_compressed(tmp, waypoints=plan.waypoints, times=plan.times, ee_path=plan.ee_path)
            files["plan_npz"] = str(npz)
        return plan, cost, files

    def clip(self, stem: str, plan, target: str, row: dict, beliefs: dict) -> str:
        cfg = self.config
        path = pv.render_clip(self.stage, plan, self.out / f"{stem}_clip.mp4", frames=cfg.clip_frames,
                              camera="overview", head_pose=head_pose_from_row(row), size=cfg.size,
                              guess_id=plan.object_id, target_id=target, beliefs=beliefs,
                              speech_text=str(row.get("speech_text") or ""), threshold=self.threshold)
        return str(path)

    def pick(self, plan) -> tuple[dict, dict | None]:
        """Executes a right pick in physics, then puts the blocks back and the arm home."""
        world, seed = self.world, self.config.seed
        res = execute(world, plan, seed=seed)
        home = None
        try:
            h = plan_home(world, world.arm_configuration(), seed=seed)
            home = {k: h[k] for k in ("planner", "planning_time_s", "duration_s", "joint_path_length_rad",
                                      "ee_path_length_m")}
        except PlanningError as exc:  # reported; the arm is put home regardless (a reset, as between trials)
            home = {"error": str(exc)}
        world.reset_objects()
        world.set_arm(world.home, fingers=panda.FINGER_OPEN)
        return asdict(res), home


def top_beliefs(ids, b, n: int = 5) -> dict:
    order = np.argsort(-b, kind="stable")[:n]
    return {ids[i]: float(b[i]) for i in order if b[i] > 0}


def run_request(filt, robot: SessionRobot, rows: list[dict], *, participant_id: str, request_id: int,
                threshold: float, config: SessionConfig, clip: bool, previous_target: str | None = None
                ) -> RequestResult:
    """One request through the closed loop (see the module docstring); ``previous_target``
    is the target of the person's previous request (what "the same as before" means)."""
    t_wall = time.perf_counter()
    if not rows:
        raise ValueError(f"request {request_id} of {participant_id} has no rows")
    target = str(rows[0]["target_id"])
    if any(str(r["target_id"]) != target for r in rows):
        raise ValueError(f"request {request_id} of {participant_id}: target_id changes within the request")
    onset = _onset(rows)
    filt.reset(previous_target=previous_target)
    if target not in filt.object_ids_:
        raise ValueError(f"request {request_id} of {participant_id}: target {target!r} is not in the scene")
    attempts: list[Attempt] = []
    plans: list = []
    blocked_until = -math.inf  # no voluntary decision before the previous answer
    robot_free = -math.inf  # when the robot finished the previous attempt's preview
    resolved = False
    last = len(rows) - 1

    def commit(k, row, oid, belief, voluntary, b):
        nonlocal robot_free
        t = float(row["t"])
        top = top_beliefs(filt.object_ids_, b)
        stem = f"{participant_id}_r{request_id}_a{len(attempts) + 1}"
        plan, cost, files = robot.attempt(stem, oid, target, row, top)
        start = max(t, robot_free)
        a = Attempt(object_id=oid, t=t, row=k, belief=float(belief), voluntary=voluntary, correct=(oid == target),
                    planning_time_s=cost["planning_time_s"], duration_s=cost["duration_s"],
                    joint_path_length_rad=cost["joint_path_length_rad"], ee_path_length_m=cost["ee_path_length_m"],
                    preview_png=files["preview_png"], overview_png=files.get("overview_png", ""),
                    plan_npz=files.get("plan_npz", ""), plan_error=cost["plan_error"], planner=cost["planner"],
                    decision_time_s=max(0.0, t - onset), robot_start_t=start, beliefs=top)
        a.answer_t = start + a.robot_time_s
        robot_free = a.answer_t
        attempts.append(a)
        plans.append(plan)
        return a

    for k, row in enumerate(rows):
        b = filt.step(row)
        if resolved:
            continue  # the recording runs on: the temporal scorer sees the whole request (OA)
        t = float(row["t"])
        if t >= blocked_until:
            d = filt.decision(threshold)
            if d is not None:
                a = commit(k, row, d[0], d[1], True, b)
                if a.correct:
                    resolved = True
                    continue
                filt.exclude(a.object_id)  # at the commit, as fusion/filter/replay.py
                blocked_until = t + a.robot_time_s
        if k == last and not resolved and filt.active_.any():
            b = filt.belief
            p = np.where(filt.active_, b, -1.0)
            i = int(np.argmax(p))
            a = commit(k, row, filt.object_ids_[i], p[i], False, b)
            if a.correct:
                resolved = True
            else:
                filt.exclude(a.object_id)

    result = RequestResult(participant_id, int(request_id), target, "unresolved", attempts, onset,
                           float(rows[-1]["t"]))
    if resolved:
        a, plan = attempts[-1], plans[-1]
        if plan is None:
            result.outcome = "pick_failed"
        else:
            if clip:
                result.clip = robot.clip(f"{participant_id}_r{request_id}", plan, target, rows[a.row], a.beliefs)
            if config.execute:
                result.execution, result.return_home = robot.pick(plan)
                result.outcome = "handed_over" if result.execution["success"] else "pick_failed"
            else:
                result.outcome = "handed_over"
    temporal = getattr(filt, "temporal", None)
    if temporal is not None and hasattr(temporal, "resolve"):
        temporal.resolve(target)  # online adaptation (a no-op without OA)
    result.wall_s = time.perf_counter() - t_wall
    return result


# What a session writes per participant (and removes from an earlier session in the same folder).
OUTPUT_PATTERNS = ("{pid}_r*_a*_first_person.png", "{pid}_r*_a*_overview.png", "{pid}_r*_a*_plan.npz",
                   "{pid}_r*_clip.mp4", "{pid}_r*_clip.gif")


def _previous_outputs(out: Path, pid: str) -> list[Path]:
    return sorted({f for pat in OUTPUT_PATTERNS for f in out.glob(pat.format(pid=pid)) if f.is_file()})


def run_session(dataset, participant_id: str, belief_filter, out, *, requests=3,
                config: SessionConfig = SessionConfig(), model: str = "",
                on_request: Callable[[RequestResult], None] | None = None) -> SessionResult:
    """Runs ``participant_id``'s requests (see :func:`select_requests`) through the
    closed loop with ``belief_filter`` (a fitted BeliefFilter, e.g. from
    :func:`fit_filter`), writing previews, plans and clips into ``out`` (files of an
    earlier session of the same participant there, OUTPUT_PATTERNS, are removed first).
    ``on_request`` is called with each finished request (progress)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ks = select_requests(dataset, participant_id, requests)
    for stale in _previous_outputs(out, participant_id):
        stale.unlink()  # a file of an earlier session would disagree with this summary
    threshold = config.threshold if config.threshold is not None else belief_filter.config.threshold
    results = []
    t0 = time.perf_counter()
    with World(_objects(dataset, participant_id)) as world, pv.PreviewStage(world, config.renderer) as stage:
        robot = SessionRobot(world, stage, out, config, threshold)
        order = [int(j) for j in dataset.requests.of_participant(participant_id)]  # as performed
        for k in ks:
            tab = dataset.request_rows(k)
            rows = [tab.row(i) for i in range(len(tab))]
            clip = config.clip == "all" or (config.clip == "first" and not any(r.clip for r in results))
            before = order.index(int(k)) - 1
            previous = str(dataset.request_rows(order[before]).row(0)["target_id"]) if before >= 0 else None
            res = run_request(belief_filter, robot, rows, participant_id=participant_id,
                              request_id=int(dataset.requests.request_id[k]), threshold=threshold,
                              config=config, clip=clip, previous_target=previous)
            results.append(res)
            if on_request is not None:
                on_request(res)
    meta = {"threshold": threshold, "wall_s": time.perf_counter() - t0, "config": asdict(config)}
    return SessionResult(participant_id, model, results, out, config, meta)
