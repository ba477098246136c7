"""Timelines from what mrfetch writes: a ``mrfetch demo`` folder, or a dataset request.

- :func:`demo_timeline`: a ``mrfetch demo`` folder (``summary.json``, the plans
  ``*_plan.npz``).  The rows come from the session's dataset (``session.dataset`` in
  the summary); the belief is the session's filter run again (the same model, fitted
  leave-one-participant-out, cached as ``mrfetch demo`` caches it), over the session's
  requests in their order so that the online adaptation is in the same state, with
  each wrong guess excluded at its commit row as the session did.  The recomputed
  belief at each commit is checked against the one the summary recorded.
- :func:`dataset_timeline`: one request of a dataset folder (also what ``mrfetch live
  --record`` writes): the filter fitted on the other participants, the decisions of
  ``mrfetch demo`` (:func:`demo.loop.session.run_session`'s request loop) with the picks
  planned but neither rendered nor executed.

Files are only read inside the session folder: a plan is looked up by its file name
there, whatever folder the summary names.
"""
from __future__ import annotations

import copy
import json
import math
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from demo.loop.commit_policy import ThresholdPolicy
from demo.loop.fitting import fit_filter
from demo.loop.interactive import run_request
from demo.loop.interactive_robot import Robot
from demo.loop.robot_cost import ScenePicks
from demo.loop.session import REPLAYED, select_requests
from demo.participants.replay import ReplayParticipant
from demo.loop.session_report import SUMMARY_JSON
from demo.view.timeline import Guess, RequestTimeline
from fusion.config import FilterConfig
from fusion.data.reader import inspect_dataset
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary

BELIEF_TOLERANCE = 1e-6  # recomputed vs recorded belief at a commit


class SourceError(ValueError):
    """A session folder or dataset request the view cannot show (the message says why)."""


@dataclass(frozen=True)
class SessionSummary:
    """What the view reads from a ``mrfetch demo`` folder's summary.json."""

    folder: Path
    dataset: Path
    participant_id: str
    model: str
    seed: int
    threshold: float
    requests: list[dict]

    @property
    def request_ids(self) -> list[int]:
        return [int(r["request_id"]) for r in self.requests]


def read_summary(folder) -> SessionSummary:
    """The summary of a ``mrfetch demo`` folder; SourceError naming the file and key otherwise."""
    folder = Path(folder)
    path = folder / SUMMARY_JSON
    if not path.is_file():
        raise SourceError(f"{folder}: no {SUMMARY_JSON} (not a mrfetch demo folder)")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SourceError(f"{path}: not readable JSON ({exc})") from None
    try:
        s, requests = doc["session"], doc["requests"]
        summary = SessionSummary(folder, Path(s["dataset"]), str(s["participant_id"]), str(s["model"]),
                                 int(s.get("seed", 0)), float(s.get("threshold", math.nan)), list(requests))
        for r in summary.requests:
            for key in ("request_id", "target_id", "attempts"):
                r[key]  # noqa: B018 (presence check)
    except (KeyError, TypeError, ValueError) as exc:
        raise SourceError(f"{path}: missing or malformed key {exc}") from None
    if any(a.get("said") for r in summary.requests for a in r["attempts"]):
        raise SourceError(f"{path}: a live session (mrfetch demo --interactive): the simulated person's rows "
                          "were not recorded, so there is nothing to replay")
    return summary


def _plan_of(folder: Path, attempt: dict) -> dict:
    """waypoints, times, ee_path of an attempt's plan file, looked up by name inside ``folder``."""
    name = Path(str(attempt.get("plan_npz") or "")).name
    if not name:
        return {}
    path = folder / name
    if not path.is_file():
        raise SourceError(f"{path}: the plan of attempt {attempt.get('object_id')!r} is missing")
    with np.load(path) as npz:
        try:
            return {k: np.array(npz[k]) for k in ("waypoints", "times", "ee_path")}
        except KeyError as exc:
            raise SourceError(f"{path}: no array {exc}") from None


def replay_beliefs(filt, rows: list[dict], wrong_at: dict[int, list[str]], target: str) -> list[np.ndarray]:
    """The belief after each row as a session's filter had it: reset, each row fused,
    the wrong guesses committed at row k (``wrong_at[k]``) excluded after it, and the
    request resolved for the online adaptation at the end (as run_request does)."""
    filt.reset()
    out = []
    for k, row in enumerate(rows):
        out.append(np.array(filt.step(row), dtype=float))
        for oid in wrong_at.get(k, ()):
            filt.exclude(oid)
    temporal = getattr(filt, "temporal", None)
    if temporal is not None and hasattr(temporal, "resolve"):
        temporal.resolve(target)
    return out


def _timeline(objects, rows, beliefs, guesses, *, participant_id, request_id, target, threshold, title):
    tl = RequestTimeline(objects, participant_id=participant_id, request_id=request_id, target_id=target,
                         title=title, threshold=threshold)
    for row, b in zip(rows, beliefs):
        tl.add_row(row, b)
    for g in guesses:
        tl.add_guess(g)
        if g.correct is False:
            tl.exclude(g.object_id, g.t)  # at the commit, as the session (docs/demo.md)
    return tl


def _read_dataset(folder: Path):
    dataset, problems = inspect_dataset(folder)
    if dataset is None:
        raise SourceError(f"{folder} is not a valid dataset:\n  " + "\n  ".join(problems))
    return dataset


def demo_timeline(folder, request_id: int | None = None, *, progress=None,
                  vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> RequestTimeline:
    """The timeline of one request of a ``mrfetch demo`` folder (default: its first);
    ``vocabulary``: the one the session was run with (the summary does not record it)."""
    summary = read_summary(folder)
    ids = summary.request_ids
    if not ids:
        raise SourceError(f"{summary.folder / SUMMARY_JSON}: the session has no requests")
    rid = ids[0] if request_id is None else int(request_id)
    if rid not in ids:
        raise SourceError(f"{summary.folder}: no request {rid} in the session; requests: "
                          f"{', '.join(map(str, ids))}")
    if not summary.dataset.is_dir():
        raise SourceError(f"{summary.folder / SUMMARY_JSON}: the session's dataset {summary.dataset} is not there")
    dataset = _read_dataset(summary.dataset)
    pid = summary.participant_id
    if pid not in dataset.participants:
        raise SourceError(f"{summary.dataset}: no participant {pid!r}")
    config = FilterConfig() if math.isnan(summary.threshold) else FilterConfig(threshold=summary.threshold)
    filt = fit_filter(dataset, pid, summary.model, config=config, seed=summary.seed, cache=True, progress=progress,
                      vocabulary=vocabulary)
    ks = select_requests(dataset, pid, ids)
    for k, req in zip(ks, summary.requests):
        rows = dataset.request_rows(k).rows()
        wrong_at: dict[int, list[str]] = {}
        for a in req["attempts"]:
            if not a["correct"]:
                wrong_at.setdefault(int(a["row"]), []).append(str(a["object_id"]))
        beliefs = replay_beliefs(filt, rows, wrong_at, str(req["target_id"]))
        if int(req["request_id"]) == rid:
            break
    ids_ = filt.object_ids_
    guesses = []
    for a in req["attempts"]:
        recorded, got = float(a["belief"]), float(beliefs[int(a["row"])][ids_.index(a["object_id"])])
        if abs(recorded - got) > BELIEF_TOLERANCE:
            warnings.warn(f"{summary.folder}: request {rid}, attempt on {a['object_id']}: the belief recomputed "
                          f"now ({got:.6f}) is not the session's ({recorded:.6f}); was the session run with "
                          "another vocabulary or another version of the code?", stacklevel=2)
        plan = _plan_of(summary.folder, a)
        guesses.append(Guess(str(a["object_id"]), float(a["t"]), belief=recorded, voluntary=bool(a["voluntary"]),
                             motion_start_t=float(a["robot_start_t"]) + float(a["planning_time_s"]),
                             correct=bool(a["correct"]), answer_t=float(a["answer_t"]), **plan))
    return _timeline(dataset.objects_of(pid).rows(), rows, beliefs, guesses, participant_id=pid, request_id=rid,
                     target=str(req["target_id"]), threshold=filt.config.threshold,
                     title=f"mrfetch demo {summary.folder.name}: {pid} request {rid} ({summary.model})")


def dataset_timeline(folder, participant_id: str | None, request_id: int | None, *, model: str = "bf+tp+oa",
                     seed: int = 0, threshold: float | None = None, progress=None,
                     vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> RequestTimeline:
    """The timeline of request ``request_id`` of ``participant_id`` in a dataset folder
    (defaults: the first participant, their first request)."""
    folder = Path(folder)
    dataset = _read_dataset(folder)
    pid = participant_id or dataset.participants[0]
    if pid not in dataset.participants:
        raise SourceError(f"{folder}: no participant {pid!r}; participants: {', '.join(dataset.participants)}")
    try:
        (k,) = select_requests(dataset, pid, 1 if request_id is None else [int(request_id)])
    except ValueError as exc:
        raise SourceError(f"{folder}: {exc}") from None
    config = FilterConfig() if threshold is None else FilterConfig(threshold=threshold)
    try:
        filt = fit_filter(dataset, pid, model, config=config, seed=seed, cache=True, progress=progress,
                          vocabulary=vocabulary)
    except ValueError as exc:
        raise SourceError(f"{folder}: {exc}") from None
    objects = dataset.objects_of(pid).rows()
    rows = dataset.request_rows(k).rows()
    rid = int(dataset.requests.request_id[k])
    start = copy.deepcopy(filt)  # the filter as it enters the request, for the belief replay
    policy = ThresholdPolicy(filt.config.threshold if threshold is None else threshold)
    target = str(rows[0]["target_id"])
    with ScenePicks(objects, seed) as picks:
        res = run_request(ReplayParticipant(dataset, pid), filt, Robot(picks), policy, request_id=rid,
                          target_id=target, config=replace(REPLAYED, seed=seed))
        plans = [picks.plan(a.object_id) for a in res.previews]
    wrong_at: dict[int, list[str]] = {}
    for a in res.previews:
        if not a.correct:
            wrong_at.setdefault(a.row, []).append(a.object_id)
    beliefs = replay_beliefs(start, rows, wrong_at, res.target_id)
    guesses = []
    for a, plan in zip(res.previews, plans):
        motion = ({"waypoints": plan.waypoints, "times": plan.times, "ee_path": plan.ee_path}
                  if plan is not None else {})
        guesses.append(Guess(a.object_id, a.t, belief=a.belief, voluntary=a.voluntary,
                             motion_start_t=a.robot_start_t + a.planning_time_s, correct=a.correct,
                             answer_t=a.answer_t, **motion))
    return _timeline(objects, rows, beliefs, guesses, participant_id=pid, request_id=rid, target=res.target_id,
                     threshold=filt.config.threshold, title=f"{folder.name}: {pid} request {rid} ({model})")
