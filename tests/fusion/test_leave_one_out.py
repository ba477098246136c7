"""Leave-one-out fits from a study's statistics equal fits on the training
participants' lists, and the pairing offsets' capped sample is drawn as documented."""
from __future__ import annotations

import pickle
import warnings
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest
from sklearn.exceptions import ConvergenceWarning

from fusion.config import FilterConfig
from fusion.data.reader import read_dataset
from fusion.evaluation.folds import Prepared, prepare
from fusion.filter.bf_model import BFModel, scored_points
from fusion.filter.keywords import UnigramModel
from fusion.filter.spatial import MODALITIES
from fusion.temporal.features import EVENT_TYPES, recognition_delay
from fusion.temporal.timing_statistics import (
    TimingStatistics,
    capped_rows,
    learn_pairing_delays,
    participant_ranks,
    training_samples,
)
from fusion.temporal.tp_model import TemporalPriorWarning, TPModel


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    from demo.participants.simulate import simulate_to
    from demo.participants.simulation_config import SceneConfig, SimulationConfig

    cfg = SimulationConfig(participants=5, requests=6, scene=SceneConfig(n_objects=8))
    return prepare(read_dataset(simulate_to(tmp_path_factory.mktemp("loo") / "ds", cfg, seed=0)))


def _others(prepared, held):
    keep = [i for i in range(len(prepared.parts)) if i != held]
    return [prepared.parts[i] for i in keep], [prepared.feats[i] for i in keep]


@pytest.mark.parametrize("held", [0, 2, 4])
def test_bf_statistics_less_one_participant_equal_a_direct_fit(prepared, held):
    config = FilterConfig()
    train, _ = _others(prepared, held)
    loo = BFModel(config).fit_statistics(prepared.bf_statistics(config), held)
    # independent reference: the residuals of the training participants, the ML variance floored
    for m in MODALITIES:
        r = np.concatenate([scored_points(p.points, p.fixation, config)[m]
                            - p.objects_xy[np.repeat(p.target, np.diff(p.offsets))] for p in train])
        r = r[np.isfinite(r).all(axis=1)]
        want = 1.0 / (2.0 * np.maximum((r**2).sum(axis=0) / len(r), config.min_sigma_m**2))
        np.testing.assert_allclose(loo.precision_[m], want, rtol=1e-12, atol=0)
    direct = UnigramModel(config.unigram_smoothing).fit(
        [(p.final_tokens[r], p.target_attributes(r)) for p in train for r in range(len(p.target))])
    assert loo.unigram_.counts_ == direct.counts_
    assert loo.unigram_.vocabulary_ == direct.vocabulary_
    assert loo.unigram_.n_requests_ == direct.n_requests_ == sum(len(p.target) for p in train)
    assert loo.train_participants_ == [p.participant_id for p in train]


def test_a_word_only_the_held_out_participant_said_is_not_in_the_fold_vocabulary(prepared):
    parts = list(prepared.parts)
    said = [tokens + Counter({("colour", "vermilion"): 2}) for tokens in parts[0].final_tokens]
    parts[0] = replace(parts[0], final_tokens=said)
    stats = Prepared(parts, prepared.feats).bf_statistics(FilterConfig())
    assert "vermilion" in BFModel().fit_statistics(stats).unigram_.vocabulary_["colour"]
    loo = BFModel().fit_statistics(stats, 0).unigram_
    direct = UnigramModel().fit([(p.final_tokens[r], p.target_attributes(r)) for p in parts[1:]
                                 for r in range(len(p.target))])
    assert "vermilion" not in loo.vocabulary_["colour"]
    assert loo.vocabulary_ == direct.vocabulary_ and loo.counts_ == direct.counts_


@pytest.mark.parametrize("held", [1, 3])
def test_tp_model_from_the_study_statistics_equals_a_fit_on_the_others(prepared, held):
    train, feats = _others(prepared, held)
    stats = prepared.timing_statistics()
    assert stats.recognition_delay(held) == recognition_delay(train)
    np.testing.assert_array_equal(stats.pairing_delays(held), learn_pairing_delays(train, feats))
    delays = learn_pairing_delays(train, feats)
    direct_samples = training_samples(train, feats, delays)
    for name in EVENT_TYPES:
        for intentional, want in ((True, direct_samples[name][0]), (False, direct_samples[name][1])):
            got = stats.samples(name, intentional, delays, held)
            np.testing.assert_array_equal(got, want)
            np.testing.assert_array_equal(stats.of_training(name, intentional, held)[0], np.isfinite(want))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TemporalPriorWarning)
        warnings.simplefilter("ignore", ConvergenceWarning)
        loo = TPModel(FilterConfig()).fit_statistics(prepared.bf_statistics(FilterConfig()), stats, held)
        direct = TPModel(FilterConfig()).fit(train, feats)
    np.testing.assert_array_equal(loo.delays_, direct.delays_)
    assert loo.n_samples_ == direct.n_samples_ and loo.observed_counts_ == direct.observed_counts_
    assert set(loo.gmms_) == set(direct.gmms_)
    for name in loo.gmms_:
        for a, b in ((loo.gmms_[name], direct.gmms_[name]), (loo.background_[name], direct.background_[name])):
            np.testing.assert_array_equal(a.means_, b.means_)
            np.testing.assert_array_equal(a.covariances_, b.covariances_)


def test_training_samples_pair_each_row_with_its_nearest_candidate(prepared):
    # against TimingFeatures.paired, the per-participant rule
    parts, feats = prepared.parts, prepared.feats
    delays = np.array([0.0, 0.8, 0.5])
    e = EVENT_TYPES.index("deictic")
    want = []
    for p, f in zip(parts, feats):
        sel = np.flatnonzero(f.etype == e)
        X = f.paired(delays, sel)
        want.append(X[np.arange(len(sel)), p.target[f.request[sel]]])
    want = np.concatenate(want)
    want = want[np.isfinite(want).any(axis=1)]
    np.testing.assert_array_equal(TimingStatistics.of(parts, feats).samples("deictic", True, delays), want)


def test_capped_rows_takes_whole_participants_in_rank_order():
    owner = np.array([2, 0, 1, 2, 0, 1, 2, 0])
    rank = np.array([1, 2, 0])  # participant 2 first, then 0, then 1
    np.testing.assert_array_equal(capped_rows(owner, 8, rank), np.arange(8))  # under the cap: all
    np.testing.assert_array_equal(capped_rows(owner, 3, rank), [0, 3, 6])  # participant 2 whole
    np.testing.assert_array_equal(capped_rows(owner, 5, rank), [0, 1, 3, 4, 6])  # ... and 0's first two rows
    # the same rank for every fold: without participant 0 the next in order fills in
    keep = owner != 0
    np.testing.assert_array_equal(np.flatnonzero(keep)[capped_rows(owner[keep], 4, rank)], [0, 2, 3, 6])
    assert participant_ranks(30, 0).tolist() == participant_ranks(30, 0).tolist()
    assert sorted(participant_ranks(30, 0).tolist()) == list(range(30))


def test_pairing_density_on_a_capped_sample_of_whole_participants(prepared):
    stats = prepared.timing_statistics()
    n = {e: len(stats.pairing[e][0]) for e in (1, 2)}
    cap = min(n.values()) - 5
    assert cap >= 10
    rank = participant_ranks(stats.n_participants, 0)
    capped = stats.pairing_delays(None, rank, cap)
    # as learned on exactly those events
    picked = replace(stats, pairing=tuple(
        (c[capped_rows(o, cap, rank)], o[capped_rows(o, cap, rank)]) for c, o in stats.pairing))
    np.testing.assert_array_equal(capped, picked.pairing_delays())
    assert not np.array_equal(capped, stats.pairing_delays())  # the cap did bite
    # under the cap: the density of every event
    np.testing.assert_array_equal(stats.pairing_delays(None, rank, max(n.values())), stats.pairing_delays())


def test_folds_above_the_cap_share_their_fits(prepared, monkeypatch):
    # with a small cap, folds that hold out a participant the cap does not reach fit the
    # same vectors; a fits dict gives them the first one's GMMs, equal to a fresh fit
    from fusion.temporal import tp_model

    cap = 12
    monkeypatch.setattr(tp_model, "MAX_INTENTIONAL_SAMPLES", cap)
    monkeypatch.setattr(tp_model, "MAX_BACKGROUND_SAMPLES", cap)
    monkeypatch.setattr(tp_model, "MAX_PAIRING_SAMPLES", cap)
    n_fits = Counter()
    fit = tp_model.TemporalGMM.fit
    monkeypatch.setattr(tp_model.TemporalGMM, "fit",
                        lambda self, X, y=None: (n_fits.update([X.tobytes()]), fit(self, X))[1])
    bf, timing = prepared.bf_statistics(FilterConfig()), prepared.timing_statistics()
    rank = participant_ranks(timing.n_participants, 0)
    last, second_last = np.argsort(rank)[::-1][:2]  # the participants the caps reach last
    first = int(np.argmin(rank))
    fits = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TemporalPriorWarning)
        warnings.simplefilter("ignore", ConvergenceWarning)
        shared = [TPModel(FilterConfig()).fit_statistics(bf, timing, h, fits) for h in (last, first, second_last)]
        fresh = TPModel(FilterConfig()).fit_statistics(bf, timing, last)
    assert max(n_fits.values()) == 2  # each distinct vector set fitted once with the dict, once fresh
    a, b, c = shared
    assert a.gmms_["deictic"] is c.gmms_["deictic"]  # another fold, the same rows: reused
    assert a.gmms_["deictic"] is not b.gmms_["deictic"]  # holding out the first participant taken changes the rows
    for name in a.gmms_:
        for x, y in ((a.gmms_[name], fresh.gmms_[name]), (a.background_[name], fresh.background_[name])):
            np.testing.assert_array_equal(x.means_, y.means_)
            np.testing.assert_array_equal(x.covariances_, y.covariances_)
            np.testing.assert_array_equal(x.weights_, y.weights_)



def test_folds_under_the_caps_store_no_fits(prepared):
    # an uncapped fit holds every training participant, a set no other fold has:
    # storing it would only cost memory
    bf, timing = prepared.bf_statistics(FilterConfig()), prepared.timing_statistics()
    fits = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TemporalPriorWarning)
        warnings.simplefilter("ignore", ConvergenceWarning)
        models = [TPModel(FilterConfig()).fit_statistics(bf, timing, h, fits) for h in range(3)]
    assert all(m.gmms_ for m in models)
    assert fits == {}

def test_fold_statistics_are_not_pickled(prepared):
    # workers get the prepared data only and gather the statistics themselves
    fresh = Prepared(prepared.parts, prepared.feats)
    before = len(pickle.dumps(fresh))
    fresh.timing_statistics()
    fresh.bf_statistics(FilterConfig())
    assert len(pickle.dumps(fresh)) == before
    copy = pickle.loads(pickle.dumps(fresh))
    np.testing.assert_array_equal(copy.timing_statistics().delays, prepared.timing_statistics().delays)


def test_gmms_fit_a_capped_subsample_of_the_training_vectors(prepared, monkeypatch):
    from fusion.temporal import tp_model

    cap = 12
    monkeypatch.setattr(tp_model, "MAX_INTENTIONAL_SAMPLES", cap)
    monkeypatch.setattr(tp_model, "MAX_BACKGROUND_SAMPLES", cap)
    fitted = []
    fit = tp_model.TemporalGMM.fit
    monkeypatch.setattr(tp_model.TemporalGMM, "fit", lambda self, X, y=None: (fitted.append(X.copy()), fit(self, X))[1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TemporalPriorWarning)
        warnings.simplefilter("ignore", ConvergenceWarning)
        tp = TPModel(FilterConfig()).fit_statistics(prepared.bf_statistics(FilterConfig()),
                                                     prepared.timing_statistics(), 0)
        first = list(fitted)
        fitted.clear()
        TPModel(FilterConfig()).fit_statistics(prepared.bf_statistics(FilterConfig()), prepared.timing_statistics(), 0)
    assert len(first) == 2 * len(tp.gmms_) and len(tp.gmms_) >= 2
    for a, b in zip(first, fitted):  # seeded: the same subsample each time
        np.testing.assert_array_equal(a, b)
    train, feats = _others(prepared, 0)
    full = training_samples(train, feats, tp.delays_)
    capped = Counter()
    for j, name in enumerate(tp.gmms_):
        for kind, X, rows in (("g", first[2 * j], full[name][0]), ("q", first[2 * j + 1], full[name][1])):
            rows = rows[:, tp.dims_[name]]
            rows = rows[np.isfinite(rows).any(axis=1)]
            assert len(X) == min(cap, len(rows))
            if len(rows) <= cap:  # under the cap: every training vector
                np.testing.assert_array_equal(X, rows)
                continue
            capped[kind] += 1  # a subsample of the training rows, in their order
            idx = [int(np.flatnonzero(np.all((rows == x) | (np.isnan(rows) & np.isnan(x)), axis=1))[0]) for x in X]
            assert idx == sorted(idx)
    assert capped["g"] >= 1 and capped["q"] >= 1


def test_fits_on_no_participant_name_the_model():
    with pytest.raises(ValueError, match="TPModel.fit needs at least one training participant"):
        TPModel(FilterConfig()).fit([], [])
    with pytest.raises(ValueError, match="BFModel.fit needs at least one training participant"):
        BFModel(FilterConfig()).fit([])
