"""MAP adaptation (Reynolds et al. 2000) against hand computations and limits."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.stats import multivariate_normal
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture

from fusion.config import ADAPTATION_CANDIDATES, NO_ADAPTATION, Adaptation, FilterConfig
from fusion.evaluation.folds import fold_batches, prepare
from fusion.filter.replay import replay
from fusion.temporal import tp_model
from fusion.temporal.gmm import TemporalGMM
from fusion.temporal.map_adapt import (
    ADAPTABLE_PARAMETERS,
    MapAdapter,
    SufficientStatistics,
    adapted_parameters,
    stacked_log_density,
)
from fusion.temporal.tp_model import TemporalPriorWarning, TPModel, choose_adaptation, inner_accuracies, pick_adaptation

ALL = ("means", "weights", "covariances")

W2 = np.array([0.6, 0.4])
M2 = np.array([[0.0, 0.0], [2.0, 1.0]])
C2 = np.array([[[0.5, 0.1], [0.1, 0.4]], [[0.3, -0.05], [-0.05, 0.6]]])
POINTS = np.array([[0.3, -0.2], [1.9, 1.4], [0.8, 0.5], [2.5, 0.7], [-0.4, 0.1]])


def _responsibilities(X, w, mu, sigma):
    """[(x, [gamma_i])] for rows observing anything; scipy marginal densities."""
    k, d = mu.shape
    out = []
    for x in X:
        o = [j for j in range(d) if not math.isnan(x[j])]
        if not o:
            continue
        p = [w[i] * multivariate_normal(mu[i][o], sigma[i][np.ix_(o, o)]).pdf(x[o])
             for i in range(k)]
        out.append((x, [pi / sum(p) for pi in p]))
    return out


def hand_reynolds(X, w, mu, sigma, r):
    """Reynolds et al. (2000) eqs. 11-14 literally, complete data, plain loops."""
    k, d = mu.shape
    gammas = _responsibilities(X, w, mu, sigma)
    T = len(gammas)
    new_w, new_mu, new_sigma = np.zeros(k), np.zeros((k, d)), np.zeros((k, d, d))
    for i in range(k):
        n_i = sum(g[i] for _, g in gammas)
        a = n_i / (n_i + r)
        new_w[i] = a * n_i / T + (1 - a) * w[i]
        for j in range(d):
            e_j = sum(g[i] * x[j] for x, g in gammas) / n_i
            new_mu[i, j] = a * e_j + (1 - a) * mu[i, j]
        for j in range(d):
            for l in range(d):
                e_jl = sum(g[i] * x[j] * x[l] for x, g in gammas) / n_i
                new_sigma[i, j, l] = (a * e_jl + (1 - a) * (sigma[i, j, l] + mu[i, j] * mu[i, l])
                                      - new_mu[i, j] * new_mu[i, l])
    return new_w / new_w.sum(), new_mu, new_sigma


def hand_missing(X, w, mu, sigma, r):
    """The documented missing-data variant, plain loops: per-dimension counts for the
    means, per-pair counts and moments for the (centred) covariances."""
    k, d = mu.shape
    gammas = _responsibilities(X, w, mu, sigma)
    T = len(gammas)
    new_w, new_mu, new_sigma = np.zeros(k), np.zeros((k, d)), np.zeros((k, d, d))
    for i in range(k):
        n_i = sum(g[i] for _, g in gammas)
        a = n_i / (n_i + r)
        new_w[i] = a * n_i / T + (1 - a) * w[i]
        for j in range(d):
            seen = [(x, g) for x, g in gammas if not math.isnan(x[j])]
            n_j = sum(g[i] for _, g in seen)
            a_j = n_j / (n_j + r)
            new_mu[i, j] = a_j * sum(g[i] * x[j] for x, g in seen) / n_j + (1 - a_j) * mu[i, j]
        m = new_mu[i]
        for j in range(d):
            for l in range(d):
                both = [(x, g) for x, g in gammas if not (math.isnan(x[j]) or math.isnan(x[l]))]
                n_jl = sum(g[i] for _, g in both)
                a_jl = n_jl / (n_jl + r)
                scatter = sum(g[i] * (x[j] - m[j]) * (x[l] - m[l]) for x, g in both) / n_jl
                prior = sigma[i, j, l] + (mu[i, j] - m[j]) * (mu[i, l] - m[l])
                new_sigma[i, j, l] = a_jl * scatter + (1 - a_jl) * prior
    return new_w / new_w.sum(), new_mu, new_sigma


@pytest.fixture
def prior2():
    return TemporalGMM.from_params(W2, M2, C2, reg_covar=1e-6)


@pytest.mark.parametrize("missing", [False, True], ids=["complete", "missing"])
def test_update_matches_hand_computation(prior2, missing):
    X = POINTS.copy()
    if missing:
        X[1, 0] = np.nan
        X[4, 1] = np.nan
        X = np.vstack([X, [np.nan, np.nan]])  # ignored: observes nothing
    got = MapAdapter(prior2, relevance=2.0, adapt=ALL).accumulate(X).adapted()
    w, mu, sigma = hand_missing(X, W2, M2, C2, r=2.0)
    if not missing:  # the missing-data variant is Reynolds when nothing is missing
        for a, b in zip((w, mu, sigma), hand_reynolds(X, W2, M2, C2, r=2.0)):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(got.weights_, w, rtol=1e-12)
    np.testing.assert_allclose(got.means_, mu, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(got.covariances_, sigma, rtol=1e-10, atol=1e-13)
    assert not np.allclose(got.means_, M2, atol=0.05)  # it really moved


def test_only_requested_parameters_change(prior2):
    for adapt in (("means",), ("weights",), ("covariances",), ("weights", "means")):
        got = MapAdapter(prior2, relevance=2.0, adapt=adapt).accumulate(POINTS).adapted()
        assert np.allclose(got.means_, M2) != ("means" in adapt)
        assert np.allclose(got.weights_, W2) != ("weights" in adapt)
        assert np.allclose(got.covariances_, C2) != ("covariances" in adapt)
    # covariances alone: scatter about the KEPT prior mean, blended with the prior
    got = MapAdapter(prior2, relevance=2.0, adapt=("covariances",)).accumulate(POINTS).adapted()
    resp = prior2.predict_proba(POINTS)
    for i in range(2):
        n = resp[:, i].sum()
        a = n / (n + 2.0)
        diff = POINTS - M2[i]
        scatter = (resp[:, i, None] * diff).T @ diff / n
        np.testing.assert_allclose(got.covariances_[i], a * scatter + (1 - a) * C2[i], rtol=1e-12)


def test_infinite_relevance_gives_the_prior(prior2, rng):
    X = rng.normal(size=(50, 2)) + 3.0
    X[rng.random(X.shape) < 0.3] = np.nan
    for r in (1e12, math.inf):
        got = MapAdapter(prior2, relevance=r, adapt=ALL).accumulate(X).adapted()
        np.testing.assert_allclose(got.weights_, W2, atol=1e-9)
        np.testing.assert_allclose(got.means_, M2, atol=1e-9)
        np.testing.assert_allclose(got.covariances_, C2, atol=1e-9)


def test_many_samples_approach_the_maximum_likelihood_step(rng):
    means = np.array([[0.0, 0.5, -0.3], [2.0, -1.0, 1.0]])
    covs = np.array([np.diag([0.10, 0.05, 0.08]), np.diag([0.06, 0.09, 0.04])])
    prior = TemporalGMM.from_params([0.5, 0.5], means, covs)
    shift = np.array([0.3, -0.2, 0.25])
    truth = TemporalGMM.from_params([0.35, 0.65], means + shift, covs * 1.3)
    labels = rng.random(20000) < truth.weights_[1]  # the truth's components, drawn directly
    X = np.where(labels[:, None], rng.multivariate_normal(truth.means_[1], truth.covariances_[1], 20000),
                 rng.multivariate_normal(truth.means_[0], truth.covariances_[0], 20000))
    got = MapAdapter(prior, relevance=16.0, adapt=ALL).accumulate(X).adapted()
    # one sklearn M-step from the prior's responsibilities = the EM-ML target
    ml = GaussianMixture(2, covariance_type="full", reg_covar=0.0, max_iter=1,
                         weights_init=prior.weights_, means_init=prior.means_,
                         precisions_init=np.linalg.inv(prior.covariances_))
    with pytest.warns(ConvergenceWarning):  # deliberately one iteration
        ml.fit(X)
    np.testing.assert_allclose(got.means_, ml.means_, atol=3e-3)
    np.testing.assert_allclose(got.weights_, ml.weights_, atol=3e-3)
    np.testing.assert_allclose(got.covariances_, ml.covariances_, atol=3e-3)
    assert np.abs(got.means_ - means).min() > 0.15  # far from the prior


def test_sufficient_statistics_add_up(prior2, rng):
    A = rng.normal(size=(40, 2)) * 1.5
    B = rng.normal(size=(25, 2)) + 1.0
    A[rng.random(A.shape) < 0.25] = np.nan
    B[rng.random(B.shape) < 0.25] = np.nan
    two = MapAdapter(prior2, adapt=ALL).accumulate(A).accumulate(B)
    one = MapAdapter(prior2, adapt=ALL).accumulate(np.vstack([A, B]))
    assert two.n_samples_ == one.n_samples_
    a, b = two.adapted(), one.adapted()
    np.testing.assert_allclose(a.weights_, b.weights_, rtol=1e-12)
    np.testing.assert_allclose(a.means_, b.means_, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(a.covariances_, b.covariances_, rtol=1e-10, atol=1e-15)
    # responsibilities against the prior, not the adapted model: re-adapting after more
    # data is not the same as adapting the adapted model (chaining)
    chained = MapAdapter(MapAdapter(prior2, adapt=ALL).accumulate(A).adapted(), adapt=ALL)
    assert not np.allclose(chained.accumulate(B).adapted().means_, b.means_)


def test_missing_dimension_only_moves_the_observed_means(prior2):
    base = MapAdapter(prior2, relevance=4.0).accumulate(POINTS)
    extra = np.array([[5.0, np.nan], [4.0, np.nan], [6.0, np.nan]])
    more = MapAdapter(prior2, relevance=4.0).accumulate(POINTS).accumulate(extra)
    a, b = base.adapted(), more.adapted()
    np.testing.assert_allclose(b.means_[:, 1], a.means_[:, 1], rtol=1e-14)
    assert b.means_[1, 0] > a.means_[1, 0] + 0.1
    # with nothing missing the per-dimension statistics are the plain Reynolds ones
    stats = base.statistics()
    for j in range(2):
        np.testing.assert_allclose(stats.pair_counts[:, j, j], stats.zeroth, rtol=1e-14)
    np.testing.assert_allclose(stats.pair_counts[:, 0, 1], stats.zeroth, rtol=1e-14)


def test_adapted_covariances_stay_positive_definite(rng):
    prior = TemporalGMM.from_params([1.0], [[0.0, 0.0]], [[[1.0, 0.9], [0.9, 1.0]]],
                                    reg_covar=1e-3)
    # a few rows see both dims (anti-correlated), many see one: per-pair alphas differ
    both = np.array([[1.0, -1.0], [-1.0, 1.0]])
    single = np.column_stack([rng.normal(0, 0.01, 200), np.full(200, np.nan)])
    single2 = single[:, ::-1]
    adapter = MapAdapter(prior, relevance=1.0, adapt=ALL)
    got = adapter.accumulate(np.vstack([both, single, single2])).adapted()
    eig = np.linalg.eigvalsh(got.covariances_[0])
    assert eig.min() >= adapter.covariance_floor * (1 - 1e-9)
    np.testing.assert_array_equal(got.covariances_[0], got.covariances_[0].T)


def test_reset_forgets_the_samples(prior2):
    adapter = MapAdapter(prior2, relevance=3.0, adapt=("weights", "means"))
    assert adapter.adapt == ("means", "weights")  # canonical order
    adapter.accumulate(POINTS)
    assert adapter.n_samples_ == len(POINTS)
    assert not np.allclose(adapter.adapted().means_, M2)
    adapter.reset()
    assert adapter.n_samples_ == 0
    np.testing.assert_array_equal(adapter.adapted().means_, M2)


def test_validation(prior2):
    assert set(ADAPTABLE_PARAMETERS) == set(ALL)
    with pytest.raises(ValueError, match="subset"):
        MapAdapter(prior2, adapt=("means", "variances"))
    with pytest.raises(ValueError, match="subset"):
        MapAdapter(prior2, adapt=())
    with pytest.raises(ValueError, match="string"):
        MapAdapter(prior2, adapt="means")
    with pytest.raises(ValueError, match="relevance"):
        MapAdapter(prior2, relevance=0.0)
    with pytest.raises(ValueError, match="fitted"):
        MapAdapter(TemporalGMM())
    with pytest.raises(ValueError, match="features"):
        MapAdapter(prior2).accumulate(np.zeros((3, 3)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        MapAdapter(prior2).accumulate(np.full((2, 2), np.nan)).adapted()  # no 0/0 warnings


# ------------------------------------------------- many adaptations at once (BF+TP+OA*)


def test_adapted_parameters_broadcast_over_relevances_and_statistics(prior2):
    """One call adapting for several relevance factors and several sets of statistics
    equals the hand computation of each."""
    X1 = POINTS.copy()
    X1[1, 0] = np.nan
    X2 = np.vstack([POINTS[:3], [[1.0, np.nan], [2.2, 0.9]]])
    stats = [MapAdapter(prior2, adapt=ALL).accumulate(X).statistics() for X in (X1, X2)]
    stacked = SufficientStatistics(*(np.stack([getattr(s, f) for s in stats]) for f in
                                     ("zeroth", "pair_counts", "pair_first", "second")),
                                   n_samples=np.array([s.n_samples for s in stats]))
    relevances = np.array([0.5, 2.0, 16.0])
    floor = MapAdapter(prior2).covariance_floor
    w, mu, sigma = adapted_parameters(W2, M2, C2, stacked, relevances[:, None], ALL, floor)
    assert mu.shape == (3, 2, 2, 2) and sigma.shape == (3, 2, 2, 2, 2)
    for a, r in enumerate(relevances):
        for b, X in enumerate((X1, X2)):
            hw, hmu, hsigma = hand_missing(X, W2, M2, C2, r)
            np.testing.assert_allclose(w[a, b], hw, rtol=1e-12)
            np.testing.assert_allclose(mu[a, b], hmu, rtol=1e-12, atol=1e-14)
            np.testing.assert_allclose(sigma[a, b], hsigma, rtol=1e-10, atol=1e-13)


def test_stacked_log_density_matches_scipy_marginals(rng):
    S, P, k, d = 2, 3, 2, 3
    w = rng.dirichlet(np.ones(k), size=(S, P))
    mu = rng.normal(size=(S, P, k, d))
    A = rng.normal(size=(S, P, k, d, d))
    sigma = A @ np.swapaxes(A, -1, -2) + 0.3 * np.eye(d)
    X = rng.normal(size=(40, d))
    X[rng.random(X.shape) < 0.35] = np.nan
    X[0] = np.nan  # nothing observed: log density 0
    index = rng.integers(P, size=len(X))
    got = stacked_log_density(w, mu, sigma, X, index)
    for s in range(S):
        for t, x in enumerate(X):
            o = np.flatnonzero(~np.isnan(x))
            if not o.size:
                assert got[s, t] == 0.0
                continue
            p = index[t]
            want = sum(w[s, p, i] * multivariate_normal(mu[s, p, i, o], sigma[s, p, i][np.ix_(o, o)]).pdf(x[o])
                       for i in range(k))
            assert got[s, t] == pytest.approx(math.log(want), rel=1e-10, abs=1e-12)


@pytest.fixture(scope="module")
def small_prepared():
    from demo.participants.simulate import simulate
    from demo.participants.simulation_config import SimulationConfig

    ds, _ = simulate(SimulationConfig(participants=4, requests=6), seed=3)
    return prepare(ds, FilterConfig())


def _fit(parts, feats):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TemporalPriorWarning)
        warnings.simplefilter("ignore", ConvergenceWarning)
        return TPModel(FilterConfig()).fit(parts, feats)


def test_every_candidate_at_once_equals_its_online_adaptation(small_prepared):
    """candidate_evidence (running sums, stacked scoring) against tp_evidence (a
    MapAdapter per type, re-adapted after every request) for every candidate."""
    prep = small_prepared
    tp = _fit(prep.parts[1:], prep.feats[1:])
    part, feat = prep.parts[0], prep.feats[0]
    grid = tp.candidate_evidence(part, feat, ADAPTATION_CANDIDATES)
    assert grid.shape == (len(ADAPTATION_CANDIDATES), len(part.t), part.n_objects)
    for c, ev in zip(ADAPTATION_CANDIDATES, grid):
        want = tp.tp_evidence(part, feat, adapt=c.adapts, adaptation=c if c.adapts else None)
        np.testing.assert_allclose(ev, want, atol=1e-9, rtol=1e-9)
    # the candidates really differ (else the comparison above proves little)
    assert len({np.round(ev, 6).tobytes() for ev in grid}) > len(ADAPTATION_CANDIDATES) // 2


def test_background_adapters_learn_from_every_other_object():
    tp = TPModel()
    tp.dims_ = {"onset": np.array([0, 2])}
    X = np.arange(2 * 3 * 3, dtype=float).reshape(2, 3, 3)
    X[1, 2] = np.nan  # nothing observed: left out
    np.testing.assert_array_equal(tp.intentional_lags("onset", X, np.array([1, 0])), X[[0, 1], [1, 0]][:, [0, 2]])
    np.testing.assert_array_equal(tp.accidental_lags("onset", X, np.array([1, 0])),
                                  np.stack([X[0, 0], X[0, 2], X[1, 1]])[:, [0, 2]])


def test_the_inner_folds_refit_without_the_inner_participant(small_prepared):
    prep = small_prepared
    candidates = (NO_ADAPTATION, Adaptation(), Adaptation(1.0, ("means", "covariances"), True))
    parts, feats = prep.parts[:3], prep.feats[:3]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TemporalPriorWarning)
        warnings.simplefilter("ignore", ConvergenceWarning)
        got = inner_accuracies(parts, feats, FilterConfig(), candidates)
        chosen, scores = choose_adaptation(parts, feats, FilterConfig(), candidates)
    want = np.zeros((3, len(candidates)))
    for j in range(3):  # by hand: refit without j, replay j once per candidate
        tp = _fit([p for i, p in enumerate(parts) if i != j], [f for i, f in enumerate(feats) if i != j])
        for s, c in enumerate(candidates):
            ev = tp.tp_evidence(parts[j], feats[j], adapt=c.adapts, adaptation=c if c.adapts else None)
            want[j, s] = 100 * replay(tp.bf_.batch([parts[j]]).with_disc(ev), 0.85).first_correct.mean()
    np.testing.assert_allclose(got, want, rtol=1e-12)
    np.testing.assert_allclose([scores[c.label] for c in candidates], want.mean(axis=0), rtol=1e-12)
    assert chosen == candidates[pick_adaptation(want)]


def test_adaptation_is_chosen_only_beyond_one_standard_error_over_none():
    # columns: none, A, B; A is best by 2 points with paired differences (2, 2, 2, 2) +- noise
    clear = np.array([[50, 52.5, 51], [60, 61.5, 60], [55, 57.5, 55], [40, 41.5, 41]])
    assert pick_adaptation(clear) == 1
    # the best beats none by 0.5 on average, the differences (+3, -2, +3, -2) have SE 1.44: noise
    noisy = np.array([[50, 53, 50], [60, 58, 60], [55, 58, 55], [40, 38, 40]], dtype=float)
    assert noisy.mean(axis=0)[1] > noisy.mean(axis=0)[0] and pick_adaptation(noisy) == 0
    assert pick_adaptation(np.array([[50, 60, 60], [50, 60, 60]])) == 1  # zero spread: the first of the best
    assert pick_adaptation(np.array([[50, 40], [50, 41]])) == 0  # nothing beats none


def test_ties_go_to_the_earlier_candidate(small_prepared):
    prep = small_prepared
    same = Adaptation(math.inf, ("means", "covariances"))  # keeps the priors, as NO_ADAPTATION
    for order in ((NO_ADAPTATION, same), (same, NO_ADAPTATION)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TemporalPriorWarning)
            warnings.simplefilter("ignore", ConvergenceWarning)
            chosen, scores = choose_adaptation(prep.parts[:3], prep.feats[:3], FilterConfig(), order)
        assert chosen is order[0] and len(set(scores.values())) == 1


def test_the_held_out_participant_never_chooses(small_prepared, monkeypatch):
    """BF+TP+OA*'s fold chooses among the training participants only."""
    seen = []

    def spy(parts, feats, config, candidates=ADAPTATION_CANDIDATES, **kw):
        seen.append([p.participant_id for p in parts])
        return NO_ADAPTATION, {}

    monkeypatch.setattr(tp_model, "choose_adaptation", spy)
    prep = small_prepared
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TemporalPriorWarning)
        warnings.simplefilter("ignore", ConvergenceWarning)
        out = fold_batches(prep, 2, ["bf+tp", "bf+tp+oa*"], FilterConfig())
    pids = prep.participants
    assert seen == [[p for p in pids if p != pids[2]]]
    # with no adaptation chosen, BF+TP+OA* is BF+TP
    np.testing.assert_array_equal(out["bf+tp+oa*"].disc, out["bf+tp"].disc)
