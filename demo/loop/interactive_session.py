"""People through the live loop: each of N people from a factory makes R requests
per model (docs/interactive.md).

The models are fitted on a dataset out of sample: each person is served by models
(and a cost policy) fitted on the dataset's other participants, matched by
participant_id (:func:`fit_out_of_sample`).  Every model
meets a fresh person from the factory (the same index and seed, so the same
person, table and targets: the comparison between models is paired), and the
people run in parallel (joblib, one task per person, all models in it so that a
scene's picks are planned once).
"""
from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path

from joblib import Parallel, delayed
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from demo.loop.commit_policy import ThresholdPolicy
from demo.loop.interactive import (
    InteractConfig,
    RequestOutcome,
    person_calibration,
    person_targets,
    run_request,
)
from demo.loop.fitting import PerPerson, Served, live_filter
from demo.loop.interactive_robot import RenderConfig, Robot, RobotFactory
from demo.loop.robot_cost import ScenePicks
from demo.loop.session import SessionResult
from demo.loop.session_record import RECORDED_BELIEFS, RECORDED_DATASET, SessionRecorderFactory
from demo.participants.protocol import load_factory
from demo.participants.protocol_checks import ParticipantError, make_person, person_objects
from fusion.config import FilterConfig
from fusion.filter.calibration import CalibrationConfig
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary

# The project's simulated people (demo/participants/reactive.py, issue 13 section 2).
DEFAULT_PERSON_MODEL = "demo.participants.reactive:make_participant"


@dataclass
class PersonRun:
    """One person's requests under every model: ``results[model]`` in request order."""

    participant_id: str
    index: int
    results: dict[str, list[RequestOutcome]]
    wall_s: float = 0.0
    cpu_s: float = 0.0  # process time spent on this person (the work, whatever the machine's load)
    planned: int = 0  # picks planned (not found in the pick-cost cache)
    rows: dict = field(default_factory=dict)  # model -> rows fused


def person_ids(person_model, n: int, seed: int) -> list[str]:
    """The participant_id of people 0..n-1 of the factory (made once each, to be
    matched against the training data before any of them is served)."""
    factory, spec = _factory(person_model)
    return [make_person(factory, i, seed, spec).participant_id for i in range(n)]


def _factory(person_model):
    if isinstance(person_model, str):
        return load_factory(person_model), person_model
    return person_model, getattr(person_model, "__name__", "")


def run_person(person_model, index: int, seed: int, fitted: Mapping, requests: int, policies: Mapping, *,
               config: InteractConfig = InteractConfig(), filter_config: FilterConfig = FilterConfig(),
               calibration_config: CalibrationConfig = CalibrationConfig(), cache: bool = True,
               robot_for: Callable | None = None, vocabulary: Vocabulary = DEFAULT_VOCABULARY,
               expect_id: str | None = None, record_for: Callable | None = None) -> PersonRun:
    """Person ``index`` of ``person_model`` (a factory or its ``MODULE:FUNCTION``) makes
    ``requests`` requests under each model of ``fitted`` ({model: fitted models}),
    deciding with ``policies[model]``; ``expect_id``: the participant_id the models were
    chosen for (:func:`run_people` with a :class:`Served`).  ``robot_for(picks, model)`` makes the robot
    (default: :class:`~demo.loop.interactive_robot.Robot`, no renders); ``vocabulary`` the one the models
    were fitted with.  ``record_for(person, objects, model)``, where given, makes the
    observer of the person's requests under a model, told the outcomes at the end
    (``finish(outcomes)``): demo.loop.session_record's recorder (``interact --renders``)."""
    t0, c0 = time.perf_counter(), time.process_time()
    factory, spec = _factory(person_model)
    first = make_person(factory, index, seed, spec)
    if expect_id is not None and first.participant_id != expect_id:
        raise ParticipantError(f"{spec}({index}, {seed}) gave participant {first.participant_id!r}, then "
                               f"{expect_id!r}: a factory must make the same person every time")
    objects = person_objects(first)
    calibration = person_calibration(first, calibration_config)
    targets = person_targets(first, objects, requests, seed)
    results, rows = {}, {}
    with ScenePicks(objects, config.seed, config.planning_time_s, cache=cache) as picks:
        for j, model in enumerate(fitted):
            person = first if j == 0 else make_person(factory, index, seed, spec)
            if person.participant_id != first.participant_id:
                raise ParticipantError(f"{spec}({index}, {seed}) gave participant {person.participant_id!r}, then "
                                       f"{first.participant_id!r}: a factory must make the same person every time")
            robot = robot_for(picks, model) if robot_for is not None else Robot(picks)
            filt = live_filter(objects, fitted[model], calibration, model, filter_config, vocabulary=vocabulary)
            recorder = record_for(person, objects, model) if record_for is not None else None
            out = []
            try:
                for r, target in enumerate(targets):
                    out.append(run_request(person, filt, robot, policies[model], request_id=r, target_id=target,
                                           config=config, previous_target=out[-1].handed_over_id if out else None,
                                           observer=recorder))
            finally:
                if hasattr(robot, "close"):
                    robot.close()
                if recorder is not None:
                    recorder.finish(out)  # the requests completed, also after a failure
            results[model] = out
            rows[model] = sum(o.n_rows for o in out)
        planned = picks.planned_
    return PersonRun(first.participant_id, index, results, time.perf_counter() - t0, time.process_time() - c0, planned,
                     rows)


def _person_task(*args, **kwargs) -> PersonRun:
    # One person per task: BLAS threads would only contend with the other workers.
    with threadpool_limits(limits=1, user_api="blas"):
        return run_person(*args, **kwargs)


def run_people(person_model, n: int, seed: int, fitted, requests: int, policies: Mapping, *,
               jobs: int = 1, progress: bool | None = None, **kwargs) -> list[PersonRun]:
    """People 0..n-1 (see :func:`run_person`), ``jobs`` at a time (joblib loky
    workers; -1: all cores); in index order whatever the order they finish in.
    ``fitted``: {model: fitted} for everyone, or a :class:`Served` (each person their
    own fold); ``policies``: {model: policy}, or a :class:`PerPerson`.
    ``progress``: a bar on stderr (None: only when stderr is a terminal)."""
    if n < 1 or requests < 1:
        raise ValueError(f"need at least one person and one request, got {n} and {requests}")
    if isinstance(person_model, str):
        load_factory(person_model)  # a clear error here, not in a worker
    if isinstance(fitted, Served) and len(fitted.ids) < n:
        raise ValueError(f"the models were fitted for {len(fitted.ids)} people, not {n}")

    def task(i):
        pid = fitted.ids[i] if isinstance(fitted, Served) else None
        fit = fitted.fitted[pid] if pid is not None else fitted
        pol = policies[pid] if isinstance(policies, PerPerson) else policies
        return delayed(_person_task)(person_model, i, seed, fit, requests, pol, expect_id=pid, **kwargs)

    disable = (not sys.stderr.isatty()) if progress is None else not progress
    bar = tqdm(total=n, desc="people", unit="person", file=sys.stderr, disable=disable, leave=False)
    runs: dict[int, PersonRun] = {}
    try:
        if jobs == 1 or n == 1:
            for i in range(n):
                f, a, kw = task(i)
                runs[i] = f(*a, **kw)
                bar.update(1)
        else:
            par = Parallel(n_jobs=jobs, backend="loky", return_as="generator_unordered")
            for run in par(task(i) for i in range(n)):
                runs[run.index] = run
                bar.update(1)
    finally:
        bar.close()
    return [runs[i] for i in range(n)]


# ----------------------------------------------------------------------------- the demo

def run_demo_session(person_model, index: int, seed: int, fitted, model: str, requests: int, out, *,
                     policy=None, session_config: RenderConfig = RenderConfig(),
                     config: InteractConfig = InteractConfig(), filter_config: FilterConfig = FilterConfig(),
                     cache: bool = True, vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> SessionResult:
    """``mrfetch demo --interactive``: person ``index`` of ``person_model`` makes
    ``requests`` live requests under ``model``, committing by ``policy`` (default: the
    paper's threshold), with the replayed demo's previews, clip and physical handover
    (``session_config``) written into ``out``; returns the session in the replayed
    demo's shape (session_report writes its summary)."""
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    policy = policy or ThresholdPolicy()
    robot_for = RobotFactory(out, getattr(policy, "threshold", None), config=session_config, per_model=False)
    # what mrfetch view OUT replays: the person's rows and the robot's beliefs (session_record)
    record_for = SessionRecorderFactory(out, getattr(policy, "threshold", math.nan), session_config, seed=seed,
                                        per_session=False)
    run = run_person(person_model, index, seed, {model: fitted}, requests, {model: policy},
                     config=config, filter_config=filter_config, cache=cache, robot_for=robot_for,
                     vocabulary=vocabulary, record_for=record_for)
    reqs = run.results[model]
    meta = {**policy.describe(), "seed": seed, "wall_s": time.perf_counter() - t0, "config": asdict(session_config),
            "loop": asdict(config), "recorded": {"dataset": RECORDED_DATASET, "beliefs": RECORDED_BELIEFS},
            "interactive": {"person_model": person_model if isinstance(person_model, str) else "", "index": index,
                            "seed": seed, "forced_after_s": config.forced_after_s,
                            "outcomes": [o.outcome for o in run.results[model]]}}
    return SessionResult(run.participant_id, model, reqs, out, session_config, meta)
