"""MAP adaptation (Reynolds et al. 2000) against hand computations and limits."""
from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from scipy.stats import multivariate_normal
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture

from fusion.temporal.gmm import TemporalGMM
from fusion.temporal.map_adapt import ADAPTABLE_PARAMETERS, MapAdapter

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
    X, _ = truth.sample(20000, random_state=rng.integers(2**32))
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


def test_reset_and_json_round_trip(prior2):
    adapter = MapAdapter(prior2, relevance=3.0, adapt=("weights", "means"))
    assert adapter.adapt == ("means", "weights")  # canonical order
    adapter.accumulate(POINTS)
    back = MapAdapter.from_dict(json.loads(json.dumps(adapter.to_dict())))
    np.testing.assert_allclose(back.adapted().means_, adapter.adapted().means_, rtol=1e-15)
    assert back.n_samples_ == adapter.n_samples_ == len(POINTS)
    adapter.reset()
    assert adapter.n_samples_ == 0
    np.testing.assert_array_equal(adapter.adapted().means_, M2)
    inf = MapAdapter(prior2, relevance=math.inf)
    assert MapAdapter.from_dict(json.loads(json.dumps(inf.to_dict()))).relevance == math.inf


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
