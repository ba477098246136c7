"""The fold runner: everything learned is fit on the other participants only.

``prepare`` does the fold-independent work once (each participant calibrated on
their own calibration data, keyword changes, lag vectors); ``run_fold`` fits the
models on all participants but the held-out one and replays the held-out
person's requests in the order performed.  Folds are independent, so they can run
in any order, in parallel, or on a cluster, with identical results.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from joblib import Parallel, delayed
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from fusion.config import PAPER_MODELS, FilterConfig, check_models
from fusion.data import Dataset
from fusion.filter.bf_model import BFModel, BFStatistics
from fusion.filter.calibration import CalibrationConfig
from fusion.filter.prepare import ParticipantRequests, participant_datasets, prepare_participant
from fusion.filter.replay import replay_thresholds
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary
from fusion.temporal.features import TimingFeatures, timing_features
from fusion.temporal.timing_statistics import TimingStatistics
from fusion.temporal.tp_model import TPModel


@dataclass
class Prepared:
    parts: list[ParticipantRequests]
    feats: list[TimingFeatures]
    # The study's statistics for leave-one-out fits, gathered on first use in each
    # process (not pickled to workers: each gathers its own once).
    _statistics: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def participants(self) -> list[str]:
        return [p.participant_id for p in self.parts]

    def bf_statistics(self, config: FilterConfig) -> BFStatistics:
        """BFStatistics of every participant (once per configuration)."""
        key = ("bf", config)
        if key not in self._statistics:
            self._statistics[key] = BFStatistics.of(self.parts, config)
        return self._statistics[key]

    def timing_statistics(self) -> TimingStatistics:
        """TimingStatistics of every participant (once)."""
        if "timing" not in self._statistics:
            self._statistics["timing"] = TimingStatistics.of(self.parts, self.feats)
        return self._statistics["timing"]

    def gmm_fits(self) -> dict:
        """The GMM fits of this process's folds (TPModel.fit_statistics's ``fits``):
        folds of a study above the caps share their training vectors."""
        return self._statistics.setdefault("gmm_fits", {})

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k != "_statistics"}

    def __setstate__(self, state):
        self.__dict__.update(state, _statistics={})


def _prepare_one(dataset: Dataset, pid: str, config: FilterConfig, calibration_config: CalibrationConfig,
                 vocabulary: Vocabulary):
    # Single-threaded BLAS, in whatever process runs it: the same results everywhere.
    with threadpool_limits(limits=1, user_api="blas"):
        part = prepare_participant(dataset, pid, calibration_config, vocabulary=vocabulary)
        return part, timing_features(part, config.tp_window_s, config.tp_after_s)


def prepare(dataset: Dataset, config: FilterConfig = FilterConfig(),
            calibration_config: CalibrationConfig = CalibrationConfig(), progress: bool = False,
            jobs: int = 1, vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> Prepared:
    """Per participant: calibration on their own calibration data, keyword changes
    (words classified with ``vocabulary``) and lag vectors.  ``jobs`` > 1 (or -1: all
    cores) prepares participants in that many joblib workers, each sent only its
    participant's rows (identical results)."""
    subsets = participant_datasets(dataset)
    pids = list(subsets)
    it = pids
    if progress:
        it = tqdm(pids, desc="calibrate + features", unit="participant", leave=False)
    if jobs == 1:
        done = [_prepare_one(subsets[pid], pid, config, calibration_config, vocabulary) for pid in it]
    else:
        par = Parallel(n_jobs=jobs, backend="loky", return_as="generator")
        done = list(par(delayed(_prepare_one)(subsets[pid], pid, config, calibration_config, vocabulary)
                        for pid in it))
    return Prepared([p for p, _ in done], [f for _, f in done])


def fold_batches(prepared: Prepared, held: int, models, config: FilterConfig, seed: int = 0):
    """Per model, the ReplayBatch of the held-out participant's requests
    (``seed``: the TPModel's random_state)."""
    models = check_models(models)
    train_idx = [i for i in range(len(prepared.parts)) if i != held]
    if not train_idx:
        raise ValueError("leave-one-participant-out needs at least two participants")
    part, feat = prepared.parts[held], prepared.feats[held]
    out = {}
    # fitted on the study's statistics less the held-out participant's, as on the list of the others
    if "bf" in models and not any(m.startswith("bf+tp") for m in models):
        out["bf"] = BFModel(config).fit_statistics(prepared.bf_statistics(config), held).batch([part])
        return out
    tp = TPModel(config, random_state=seed).fit_statistics(prepared.bf_statistics(config),
                                                           prepared.timing_statistics(), held, prepared.gmm_fits())
    base = tp.bf_.batch([part])
    if "bf" in models:
        out["bf"] = base
    if "bf+tp+oa*" in models:
        # chosen by leave-one-participant-out over the training participants only
        train = [prepared.parts[i] for i in train_idx]
        tp.select_adaptation(train, [prepared.feats[i] for i in train_idx])
    for model in models:
        if model != "bf":
            out[model] = base.with_disc(tp.evidence_of(model, part, feat))
    return out


def run_fold(prepared: Prepared, held: int, models=PAPER_MODELS, config: FilterConfig = FilterConfig(),
             thresholds=None, busy_time=None, seed: int = 0) -> dict:
    """{model: {threshold: ReplayResult}} for one held-out participant."""
    thresholds = [config.threshold] if thresholds is None else list(thresholds)
    batches = fold_batches(prepared, held, models, config, seed)
    # every threshold in one replay per model (fusion.filter.replay.replay_thresholds)
    return {m: dict(zip(thresholds, replay_thresholds(b, thresholds, busy_time=busy_time)))
            for m, b in batches.items()}
