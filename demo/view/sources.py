"""Timelines from what mrfetch writes: a ``mrfetch demo`` folder, or a dataset request.

- :func:`demo_timeline`: a ``mrfetch demo`` folder (``summary.json``, the plans
  ``*_plan.npz``).  The rows come from the session's dataset (``session.dataset`` in
  the summary); the belief is the session's filter run again (the same model, fitted
  leave-one-participant-out, cached as ``mrfetch demo`` caches it), over the session's
  requests in their order so that the online adaptation is in the same state, with
  each wrong guess excluded at its commit row as the session did.  The recomputed
  belief at each commit is checked against the one the summary recorded.
- the same for a recorded live-loop session (``interact --renders``' DIR/MODEL/PARTICIPANT,
  demo/loop/session_record.py, :func:`interact_session` finds it): a demo-shaped
  summary whose rows and beliefs were recorded as the person and the robot had them;
  the answers are the ones the robot heard, a "no" excludes at the answer.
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
from demo.loop.session_record import belief_key
from demo.loop.session_report import SUMMARY_JSON
from demo.view.timeline import Guess, RequestTimeline
from fusion.config import MODELS, FilterConfig
from fusion.data.reader import inspect_dataset
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary

BELIEF_TOLERANCE = 1e-6  # recomputed vs recorded belief at a commit


class SourceError(ValueError):
    """A session folder or dataset request the view cannot show (the message says why)."""


@dataclass(frozen=True)
class SessionSummary:
    """What the view reads from a ``mrfetch demo`` folder's summary.json.  ``recorded``:
    the names of the recorded dataset and beliefs inside the folder (a live-loop session,
    demo/loop/session_record.py), or {} (a replayed demo: its belief is recomputed)."""

    folder: Path
    dataset: Path
    participant_id: str
    model: str
    seed: int
    threshold: float
    requests: list[dict]
    recorded: dict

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
        recorded = dict(s.get("recorded") or {})
        for key in ("dataset", "beliefs") if recorded else ():
            if not isinstance(recorded[key], str) or Path(recorded[key]).name != recorded[key]:
                raise ValueError(f"'recorded.{key}' must name a file inside the folder, got {recorded[key]!r}")
        threshold = s.get("threshold", math.nan)
        summary = SessionSummary(folder, folder / recorded["dataset"] if recorded else Path(s["dataset"]),
                                 str(s["participant_id"]), str(s["model"]), int(s.get("seed", 0)),
                                 math.nan if threshold is None else float(threshold), list(requests), recorded)
        for r in summary.requests:
            for key in ("request_id", "target_id", "attempts"):
                r[key]  # noqa: B018 (presence check)
    except (KeyError, TypeError, ValueError) as exc:
        raise SourceError(f"{path}: missing or malformed key {exc}") from None
    if not recorded and any(a.get("said") for r in summary.requests for a in r["attempts"]):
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


def _number(x) -> float:
    return math.nan if x is None else float(x)


HEARD = {"yes": True, "no": False}  # a live-loop attempt's answer as the robot heard it


def attempt_guess(attempt: dict, plan: dict) -> tuple[Guess, float | None]:
    """An attempt of a summary as the page shows it, and the time its object was
    excluded (None: never).  A replayed demo's attempt (no "heard") is answered
    right or wrong at ``answer_t`` and, when wrong, excluded at its commit (as the
    replay does, docs/demo.md).  A live-loop attempt ("heard": "yes", "no" or "")
    is answered as the robot heard it, at ``answer_t``, and excluded there after a
    "no"; an attempt nobody answered has no answer."""
    a = attempt
    t = float(a["t"])
    if "heard" in a:
        correct = HEARD.get(str(a["heard"] or ""))
        answer_t = _number(a.get("answer_t")) if correct is not None else math.nan
        excluded = answer_t if correct is False else None
    else:
        correct, answer_t = bool(a["correct"]), _number(a["answer_t"])
        excluded = None if correct else t
    guess = Guess(str(a["object_id"]), t, belief=float(a["belief"]), voluntary=bool(a["voluntary"]),
                  motion_start_t=float(a["robot_start_t"]) + float(a["planning_time_s"]), correct=correct,
                  answer_t=answer_t, **plan)
    return guess, excluded


def _timeline(objects, rows, beliefs, guesses, *, participant_id, request_id, target, threshold, title):
    """``guesses``: (Guess, the exclusion's time or None) in commit order."""
    tl = RequestTimeline(objects, participant_id=participant_id, request_id=request_id, target_id=target,
                         title=title, threshold=threshold)
    for row, b in zip(rows, beliefs):
        tl.add_row(row, b)
    for g, excluded in guesses:
        tl.add_guess(g)
        if excluded is not None:
            tl.exclude(g.object_id, excluded)
    return tl


def _read_dataset(folder: Path):
    dataset, problems = inspect_dataset(folder)
    if dataset is None:
        raise SourceError(f"{folder} is not a valid dataset:\n  " + "\n  ".join(problems))
    return dataset


def recorded_beliefs(summary: SessionSummary, request_id: int, object_ids: list[str], n_rows: int) -> list[np.ndarray]:
    """A recorded session's belief after each of the request's ``n_rows`` rows, over
    ``object_ids`` (the scene's order); SourceError naming the file otherwise."""
    path = summary.folder / summary.recorded["beliefs"]
    key = belief_key(request_id)
    try:
        with np.load(path) as npz:
            ids, b = [str(x) for x in npz["object_ids"]], np.array(npz[key], dtype=float)
    except FileNotFoundError:
        raise SourceError(f"{path}: the recorded beliefs are missing") from None
    except KeyError as exc:
        raise SourceError(f"{path}: no array {exc}") from None
    except (OSError, ValueError) as exc:
        raise SourceError(f"{path}: not a readable .npz ({exc})") from None
    if sorted(ids) != sorted(object_ids):
        raise SourceError(f"{path}: object_ids {ids} are not the scene's {object_ids}")
    if b.shape != (n_rows, len(ids)):
        raise SourceError(f"{path}: {key} has shape {b.shape}, expected ({n_rows}, {len(ids)}): one belief per "
                          "row of the recorded request")
    return list(b[:, [ids.index(o) for o in object_ids]])


def demo_timeline(folder, request_id: int | None = None, *, progress=None,
                  vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> RequestTimeline:
    """The timeline of one request of a ``mrfetch demo`` folder (default: its first);
    ``vocabulary``: the one the session was run with (the summary does not record it).
    A folder that recorded its session (``interact --renders``' DIR/MODEL/PARTICIPANT,
    demo/loop/session_record.py) gives its rows and beliefs as recorded; a replayed
    demo's belief is recomputed."""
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
    objects = dataset.objects_of(pid).rows()
    object_ids = [str(o["object_id"]) for o in objects]
    if summary.recorded:
        try:
            (k,) = select_requests(dataset, pid, [rid])
        except ValueError as exc:
            raise SourceError(f"{summary.dataset}: {exc}") from None
        req = summary.requests[ids.index(rid)]
        rows = dataset.request_rows(k).rows()
        beliefs = recorded_beliefs(summary, rid, object_ids, len(rows))
        threshold = summary.threshold
    else:
        beliefs, rows, req, threshold = _replayed(summary, dataset, rid, progress, vocabulary)
    guesses = []
    for a in req["attempts"]:
        recorded, got = float(a["belief"]), float(beliefs[int(a["row"])][object_ids.index(a["object_id"])])
        if abs(recorded - got) > BELIEF_TOLERANCE:
            warnings.warn(f"{summary.folder}: request {rid}, attempt on {a['object_id']}: the belief "
                          f"{'recorded' if summary.recorded else 'recomputed now'} ({got:.6f}) is not the "
                          f"summary's ({recorded:.6f}); was the session run with another vocabulary or another "
                          "version of the code?", stacklevel=2)
        guesses.append(attempt_guess(a, _plan_of(summary.folder, a)))
    return _timeline(objects, rows, beliefs, guesses, participant_id=pid, request_id=rid,
                     target=str(req["target_id"]), threshold=threshold,
                     title=(f"mrfetch interact: {pid} request {rid} ({summary.model})" if summary.recorded else
                            f"mrfetch demo {summary.folder.name}: {pid} request {rid} ({summary.model})"))


def _replayed(summary: SessionSummary, dataset, rid: int, progress, vocabulary):
    """(beliefs, rows, the summary's request, threshold) of a replayed demo's request
    ``rid``: the session's filter run again over its requests up to ``rid``."""
    pid = summary.participant_id
    config = FilterConfig() if math.isnan(summary.threshold) else FilterConfig(threshold=summary.threshold)
    filt = fit_filter(dataset, pid, summary.model, config=config, seed=summary.seed, cache=True, progress=progress,
                      vocabulary=vocabulary)
    ks = select_requests(dataset, pid, summary.request_ids)
    for k, req in zip(ks, summary.requests):
        rows = dataset.request_rows(k).rows()
        wrong_at: dict[int, list[str]] = {}
        for a in req["attempts"]:
            if not a["correct"]:
                wrong_at.setdefault(int(a["row"]), []).append(str(a["object_id"]))
        beliefs = replay_beliefs(filt, rows, wrong_at, str(req["target_id"]))
        if int(req["request_id"]) == rid:
            break
    return beliefs, rows, req, filt.config.threshold


def interact_sessions(folder) -> dict[tuple[str, str], Path]:
    """The recorded sessions of an ``interact --renders`` folder: {(model, participant):
    DIR/MODEL/PARTICIPANT}; ``folder`` may be DIR or one DIR/MODEL."""
    folder = Path(folder)
    found = {}
    for model in MODELS:
        base = folder if folder.name == model else folder / model
        if base.is_dir():
            for sub in sorted(base.iterdir()):
                if (sub / SUMMARY_JSON).is_file():
                    found[(model, sub.name)] = sub
    return found


def interact_session(folder, model: str | None, participant_id: str | None) -> Path:
    """The session folder of ``model`` (default: the first recorded, in MODELS' order)
    and ``participant_id`` (default: the first) in an ``interact --renders`` folder."""
    found = interact_sessions(folder)
    if not found:
        raise SourceError(f"{folder}: no recorded interact session (DIR/MODEL/PARTICIPANT/summary.json)")
    models = list(dict.fromkeys(m for m, _ in found))
    model = model or models[0]
    if model not in models:
        raise SourceError(f"{folder}: no session of model {model!r}; recorded: {', '.join(models)}")
    people = [p for m, p in found if m == model]
    pid = participant_id or people[0]
    if pid not in people:
        raise SourceError(f"{folder}: no participant {pid!r} under {model}; participants: {', '.join(people)}")
    return found[(model, pid)]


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
        guesses.append((Guess(a.object_id, a.t, belief=a.belief, voluntary=a.voluntary,
                              motion_start_t=a.robot_start_t + a.planning_time_s, correct=a.correct,
                              answer_t=a.answer_t, **motion), None if a.correct else a.t))
    return _timeline(objects, rows, beliefs, guesses, participant_id=pid, request_id=rid, target=res.target_id,
                     threshold=filt.config.threshold, title=f"{folder.name}: {pid} request {rid} ({model})")
