"""TemporalGMM and the missing-data EM against sklearn, scipy and closed-form facts."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.special import logsumexp
from scipy.stats import multivariate_normal
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_limits

from fusion.temporal.gmm import TemporalGMM, n_free_parameters
from fusion.temporal.missing_em import fit_gmm_missing

MEANS = np.array([[-0.4, 0.1, 0.3], [1.5, 1.2, -0.8]])
COVS = np.array(
    [
        [[0.09, 0.03, 0.0], [0.03, 0.06, 0.01], [0.0, 0.01, 0.05]],
        [[0.04, -0.01, 0.0], [-0.01, 0.05, 0.0], [0.0, 0.0, 0.08]],
    ]
)


def two_clusters(rng, n=(300, 200)):
    return np.vstack(
        [rng.multivariate_normal(MEANS[j], COVS[j], size=n[j]) for j in range(2)]
    )


def knock_out(rng, X, p):
    """MCAR missing entries with probability p; every row keeps one observed entry."""
    X = X.copy()
    mask = rng.random(X.shape) < p
    mask[np.arange(len(X)), rng.integers(0, X.shape[1], len(X))] = False
    X[mask] = np.nan
    return X


def scipy_mixture_logpdf(x, weights, means, covs):
    """Independent reference: log density of the observed entries of one row."""
    o = ~np.isnan(x)
    if not o.any():
        return 0.0
    return logsumexp(
        [
            math.log(w) + multivariate_normal(m[o], c[np.ix_(o, o)]).logpdf(x[o])
            for w, m, c in zip(weights, means, covs)
        ]
    )


# ------------------------------------------------------------ missing-data EM


def test_missing_em_equals_sklearn_on_complete_data(rng):
    X = two_clusters(rng)
    w0 = np.array([0.4, 0.6])
    m0 = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, -0.5]])
    c0 = np.array([np.eye(3) * 0.5, np.eye(3) * 0.3])
    gm = GaussianMixture(
        2, covariance_type="full", weights_init=w0, means_init=m0,
        precisions_init=np.linalg.inv(c0), reg_covar=1e-6, max_iter=200, tol=1e-6,
    ).fit(X)
    res = fit_gmm_missing(X, w0, m0, c0, reg_covar=1e-6, max_iter=200, tol=1e-6)
    assert res.converged and gm.converged_
    assert res.n_iter == gm.n_iter_
    np.testing.assert_allclose(res.weights, gm.weights_, atol=1e-6)
    np.testing.assert_allclose(res.means, gm.means_, atol=1e-6)
    np.testing.assert_allclose(res.covariances, gm.covariances_, atol=1e-6)
    assert res.mean_log_likelihood == pytest.approx(gm.lower_bound_, abs=1e-6)


def _em_step_by_rows(X, weights, means, covs, reg_covar):
    """Independent reference: one EM step for missing data written row by row
    (scipy densities of each row's observed entries; conditional means and
    covariances of its missing ones by linear solves)."""
    n, d = X.shape
    k = len(weights)
    loglik = np.array([[math.log(weights[j]) + multivariate_normal(means[j][o], covs[j][np.ix_(o, o)]).logpdf(x[o])
                        for j in range(k)] for x, o in ((x, ~np.isnan(x)) for x in X)])
    norm = logsumexp(loglik, axis=1)
    resp = np.exp(loglik - norm[:, None])
    x_hat = np.zeros((k, n, d))
    extra = np.zeros((k, n, d, d))
    for i, x in enumerate(X):
        o, m = ~np.isnan(x), np.isnan(x)
        for j in range(k):
            x_hat[j, i] = np.where(o, x, 0.0)
            if m.any():
                s_oo, s_mo = covs[j][np.ix_(o, o)], covs[j][np.ix_(m, o)]
                x_hat[j, i, m] = means[j][m] + s_mo @ np.linalg.solve(s_oo, x[o] - means[j][o])
                extra[j, i][np.ix_(m, m)] = covs[j][np.ix_(m, m)] - s_mo @ np.linalg.solve(s_oo, s_mo.T)
    nk = resp.sum(axis=0) + 10 * np.finfo(float).eps
    new_means = np.einsum("nk,knd->kd", resp, x_hat) / nk[:, None]
    new_covs = np.array([
        ((resp[:, j, None, None] * (np.einsum("nd,ne->nde", x_hat[j] - new_means[j], x_hat[j] - new_means[j])
                                     + extra[j])).sum(axis=0)) / nk[j] + reg_covar * np.eye(d)
        for j in range(k)])
    return norm.mean(), nk / n, new_means, new_covs


def test_missing_em_step_equals_a_row_by_row_em_step(rng):
    X = knock_out(rng, two_clusters(rng, (120, 80)), 0.4)
    w0, m0 = np.array([0.3, 0.7]), MEANS + 0.2
    for steps in (1, 2):
        w, m, c = w0, m0, COVS
        for _ in range(steps):
            ll, w, m, c = _em_step_by_rows(X, w, m, c, 1e-6)
        res = fit_gmm_missing(X, w0, m0, COVS, reg_covar=1e-6, max_iter=steps, tol=0.0)
        assert res.n_iter == steps
        assert res.mean_log_likelihood == pytest.approx(ll, abs=1e-12)
        np.testing.assert_allclose(res.weights, w, atol=1e-12)
        np.testing.assert_allclose(res.means, m, atol=1e-12)
        np.testing.assert_allclose(res.covariances, c, atol=1e-12)


def _observed_nll(theta, groups, d):
    """Negative observed-data log-likelihood of one Gaussian; theta = mean, log-Cholesky.
    ``groups``: [(observed mask, rows restricted to it)]."""
    mu = theta[:d]
    L = np.zeros((d, d))
    L[np.tril_indices(d)] = theta[d:]
    L[np.diag_indices(d)] = np.exp(np.diag(L))
    cov = L @ L.T
    total = 0.0
    for o, rows in groups:
        c = cov[np.ix_(o, o)]
        diff = rows - mu[o]
        _, logdet = np.linalg.slogdet(c)
        maha = np.einsum("ni,ni->n", diff, np.linalg.solve(c, diff.T).T)
        total += 0.5 * (maha + logdet + o.sum() * math.log(2 * math.pi)).sum()
    return total


def test_missing_em_reaches_observed_data_mle_single_gaussian(rng):
    d = 3
    X = knock_out(rng, rng.multivariate_normal(MEANS[0], COVS[0], size=80), 0.3)
    res = fit_gmm_missing(
        X, [1.0], [np.nanmean(X, axis=0)], [np.diag(np.nanvar(X, axis=0))],
        reg_covar=0.0, max_iter=5000, tol=1e-12,
    )
    assert res.converged
    history = [fit_gmm_missing(X, [1.0], [np.nanmean(X, axis=0)], [np.diag(np.nanvar(X, axis=0))],
                               reg_covar=0.0, max_iter=i, tol=0.0).mean_log_likelihood for i in range(1, 25)]
    assert (np.diff(history) >= -1e-10).all(), "EM must not decrease the likelihood"

    theta0 = np.concatenate([np.nanmean(X, axis=0), np.zeros(d * (d + 1) // 2)])
    theta0[d:][[0, 2, 5]] = np.log(np.nanstd(X, axis=0))  # diagonal of tril(3) in order
    obs = ~np.isnan(X)
    groups = []
    for pattern in {tuple(r) for r in obs}:
        o = np.array(pattern)
        groups.append((o, X[(obs == o).all(axis=1)][:, o]))
    opt = minimize(_observed_nll, theta0, args=(groups, d), method="BFGS",
                   options={"gtol": 1e-7, "maxiter": 2000})
    mu_opt = opt.x[:d]
    L = np.zeros((d, d))
    L[np.tril_indices(d)] = opt.x[d:]
    L[np.diag_indices(d)] = np.exp(np.diag(L))
    em_nll = -len(X) * TemporalGMM.from_params(
        res.weights, res.means, res.covariances).score_samples(X).mean()
    assert em_nll <= opt.fun + 1e-6
    np.testing.assert_allclose(res.means[0], mu_opt, atol=1e-4)
    np.testing.assert_allclose(res.covariances[0], L @ L.T, atol=1e-4)


def test_fit_with_missing_recovers_the_mixture(rng):
    X = knock_out(rng, two_clusters(rng, (1200, 800)), 0.35)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConvergenceWarning)  # the missing-data EM converges
        model = TemporalGMM(n_components_range=(1, 2, 3)).fit(X)
    assert model.n_components_ == 2
    order = np.argsort(model.means_[:, 0])
    np.testing.assert_allclose(model.means_[order], MEANS, atol=0.05)
    np.testing.assert_allclose(model.covariances_[order], COVS, atol=0.02)
    np.testing.assert_allclose(np.sort(model.weights_), [0.4, 0.6], atol=0.04)
    # BIC with the observed-data log-likelihood of each candidate
    ll = model.score_samples(X).sum()
    expected = -2 * ll + n_free_parameters(2, 3) * math.log(len(X))
    assert model.bic_[2] == pytest.approx(expected, rel=1e-10)


# -------------------------------------------------------------------- fitting


def test_complete_data_fit_is_sklearn_and_bic_matches(rng):
    X = two_clusters(rng)
    model = TemporalGMM(n_components_range=(1, 2, 3), reg_covar=1e-4, random_state=3).fit(X)
    assert set(model.bic_) == {1, 2, 3}
    for k in (1, 2, 3):
        with threadpool_limits(limits=1):  # as fit does: threads only slow tiny k-means
            gm = GaussianMixture(k, covariance_type="full", reg_covar=1e-4, max_iter=300,
                                 tol=1e-4, random_state=3).fit(X)
        assert model.bic_[k] == pytest.approx(gm.bic(X), rel=1e-10)
        if k == 2:
            ref = gm
    assert model.n_components_ == 2 == min(model.bic_, key=model.bic_.get)
    np.testing.assert_array_equal(model.means_, ref.means_)
    np.testing.assert_array_equal(model.covariances_, ref.covariances_)
    np.testing.assert_allclose(model.score_samples(X), ref.score_samples(X), atol=1e-10)
    np.testing.assert_allclose(model.predict_proba(X), ref.predict_proba(X), atol=1e-10)


def test_bic_picks_one_component_for_one_gaussian(rng):
    X = rng.multivariate_normal(MEANS[1], COVS[1], size=400)
    assert TemporalGMM().fit(X).n_components_ == 1


def test_all_missing_rows_are_dropped(rng):
    X = knock_out(rng, two_clusters(rng, (60, 40)), 0.2)
    padded = np.vstack([X[:30], np.full((5, 3), np.nan), X[30:]])
    a = TemporalGMM(n_components_range=(1, 2)).fit(X)
    b = TemporalGMM(n_components_range=(1, 2)).fit(padded)
    np.testing.assert_allclose(b.means_, a.means_, atol=1e-12)
    assert b.bic_ == pytest.approx(a.bic_)


def test_too_few_samples_skip_candidates_then_raise(rng):
    X = two_clusters(rng, (5, 5))  # 10 rows, d + 1 = 4 per component
    model = TemporalGMM().fit(X)
    assert set(model.bic_) == {1, 2}  # 3 and 4 components would need 12 and 16 rows
    with pytest.raises(ValueError, match="usable rows"):
        TemporalGMM().fit(X[:3])
    with pytest.raises(ValueError, match="usable rows"):
        TemporalGMM(n_components_range=(2,), min_samples_per_component=6).fit(X)


def test_bad_inputs_raise_clear_errors(rng):
    X = two_clusters(rng, (20, 20))
    X[:, 1] = np.nan
    with pytest.raises(ValueError, match=r"dimension\(s\) \[1\]"):
        TemporalGMM().fit(X)
    with pytest.raises(ValueError, match="inf"):
        TemporalGMM().fit(np.array([[0.0, np.inf, 1.0]] * 10))
    with pytest.raises(ValueError, match="2-D"):
        TemporalGMM().fit(np.zeros(10))
    with pytest.raises(ValueError, match="no row"):
        TemporalGMM().fit(np.full((4, 3), np.nan))
    with pytest.raises(ValueError, match="init_params"):
        TemporalGMM(init_params="magic").fit(two_clusters(rng))
    with pytest.raises(ValueError, match="n_components_range"):
        TemporalGMM(n_components_range=()).fit(two_clusters(rng))
    model = TemporalGMM.from_params([1.0], [[0.0, 0.0, 0.0]], [np.eye(3)])
    with pytest.raises(ValueError, match="features"):
        model.score_samples(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="positive definite"):
        TemporalGMM.from_params([1.0], [[0.0, 0.0]], [[[1.0, 2.0], [2.0, 1.0]]])
    with pytest.raises(ValueError, match="sum to 1"):
        TemporalGMM.from_params([0.5, 0.2], [[0.0], [1.0]], [[[1.0]], [[1.0]]])


# -------------------------------------------------------------------- scoring


def test_score_samples_marginalises_missing_dims_like_scipy(rng):
    weights = np.array([0.5, 0.3, 0.2])
    means = rng.normal(size=(3, 3))
    A = rng.normal(size=(3, 3, 3))
    covs = A @ np.swapaxes(A, 1, 2) + 0.2 * np.eye(3)
    model = TemporalGMM.from_params(weights, means, covs)
    X = rng.normal(size=(160, 3)) * 1.5
    X[rng.random(X.shape) < 0.4] = np.nan  # all 8 patterns, interleaved
    X[:4] = np.nan
    got = model.score_samples(X)
    want = np.array([scipy_mixture_logpdf(x, weights, means, covs) for x in X])
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)
    assert (got[:4] == 0.0).all()
    # responsibilities from the observed sub-vector; all-missing rows get the weights
    resp = model.predict_proba(X)
    np.testing.assert_allclose(resp[:4], np.tile(weights, (4, 1)))
    x = X[10]
    o = ~np.isnan(x)
    if o.any():
        comp = [w * multivariate_normal(m[o], c[np.ix_(o, o)]).pdf(x[o])
                for w, m, c in zip(weights, means, covs)]
        np.testing.assert_allclose(resp[10], np.array(comp) / sum(comp), rtol=1e-10)
