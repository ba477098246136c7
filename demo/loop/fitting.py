"""Fitting the models that serve a person, out of sample: each person is served by
models fitted on the dataset's *other* participants (matched by participant_id), the
person's own calibration data mapping their head and hands.  One path for the demo,
``interact``, ``live`` and the viewer: :func:`fit_folds` (many held-out people at once,
sharing the work as the evaluation's folds do), of which :func:`fit_models` is one fold
and :func:`fit_filter` the live filter of one person.  Fits are cached (demo/cache.py)."""
from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

from joblib import Parallel, delayed
from threadpoolctl import threadpool_limits

import fusion
from demo.cache import dataset_key, entry, read_pickle, write_pickle
from fusion.config import LANGUAGE_MODELS, FilterConfig, check_models
from fusion.evaluation.folds import prepare
from fusion.filter.belief_filter import BeliefFilter
from fusion.filter.bf_model import BFModel
from fusion.filter.calibration import Calibration, CalibrationConfig
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary
from fusion.temporal.live_scorer import LiveTemporalScorer
from fusion.temporal.tp_model import TPModel

CACHE_FOLDER = "demo-models"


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
    (demo/cache.py) and reused for a dataset read from a folder (docs/demo.md).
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


def kind_for(models) -> str:
    """The one :func:`fit_models` kind that serves all of ``models`` (one TPModel serves
    every model, BF using its BF part, as the evaluation's folds do)."""
    kinds = {model_kind(m) for m in check_models(models)}
    return "tp-chosen" if "tp-chosen" in kinds else ("tp" if "tp" in kinds else "bf")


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
        fitted = read_pickle(paths[pid])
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
            write_pickle(paths[pid], out[pid])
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


def fit_interactive(dataset, models, config: FilterConfig = FilterConfig(),
                    calibration_config: CalibrationConfig = CalibrationConfig(), seed: int = 0, cache: bool = True,
                    progress: Callable[[str], None] | None = None,
                    vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> dict:
    """{model: fitted} on every participant of ``dataset``: one TPModel serves all
    the models (BF uses its BF part, as the evaluation's folds do; with BF+TP+OA*
    among them, its adaptation is chosen too); ``vocabulary`` classifies the words."""
    models = check_models(models)
    kind = kind_for(models)
    fitted = fit_models(dataset, kind, config=config, calibration_config=calibration_config, seed=seed, cache=cache,
                        progress=progress, vocabulary=vocabulary)
    return {m: fitted for m in models}


@dataclass
class Served:
    """What serves each person, out of sample: person ``index`` is ``ids[index]``;
    ``fitted[pid]`` ({model: fitted}) was fitted on the participants ``training[pid]``
    of the dataset, never on ``pid`` (matched by participant_id); ``cost[pid]``
    ({model: CostPolicy}) learned on the same participants, where asked for."""

    ids: list
    fitted: dict
    training: dict
    cost: dict = field(default_factory=dict)

    def cost_policies(self) -> "PerPerson":
        """The cost policies, as run_people's ``policies``."""
        return PerPerson(self.cost)


class PerPerson(dict):
    """``policies`` for :func:`run_people` that differ by person: {pid: {model: policy}}."""


def fit_out_of_sample(dataset, models, participant_ids, config: FilterConfig = FilterConfig(),
                      calibration_config: CalibrationConfig = CalibrationConfig(), seed: int = 0, cache: bool = True,
                      progress: Callable[[str], None] | None = None, vocabulary: Vocabulary = DEFAULT_VOCABULARY,
                      jobs: int = 1) -> Served:
    """Leave-one-participant-out for the people served: for each of ``participant_ids``,
    the models (as :func:`fit_interactive`) fitted on every participant of ``dataset``
    whose participant_id is not theirs; a person who is not in the dataset is served by
    the fit on all of them.  Folds share their work (demo.loop.session.fit_folds)."""
    models = check_models(models)
    kind = kind_for(models)
    pids = list(participant_ids)
    folds = fit_folds(dataset, kind, pids, config=config, calibration_config=calibration_config, seed=seed,
                      cache=cache, progress=progress, vocabulary=vocabulary, jobs=jobs)
    return Served(pids, {pid: {m: folds[pid] for m in models} for pid in pids},
                  {pid: list(trained_on(folds[pid])) for pid in pids})


def trained_on(fitted) -> list[str]:
    """The participants whose recordings a fitted BFModel or TPModel learned from."""
    return list((fitted.bf_ if isinstance(fitted, TPModel) else fitted).train_participants_)


def _cache_path(dataset, pid, kind, config, calibration_config, seed, vocabulary) -> Path | None:
    """A fit is reused only for the same dataset files, participant, kind, seed and
    configuration, and the same fusion source (demo/cache.py's rule)."""
    name = dataset_key(dataset, fusion, pid=pid, kind=kind, seed=seed, config=asdict(config),
                       calibration=asdict(calibration_config), vocabulary=vocabulary.fingerprint())
    if name is None:
        return None
    return entry(CACHE_FOLDER, f"{pid or 'all'}-{kind}-{name}.pkl")


def _objects(dataset, pid: str) -> list[dict]:
    tab = dataset.objects_of(pid)
    return [tab.row(i) for i in range(len(tab))]
