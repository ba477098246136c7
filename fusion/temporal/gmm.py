"""Full-covariance Gaussian mixtures over time lags with missing entries (NaN): the
temporal priors' densities.

``TemporalGMM().fit(X)`` chooses the number of components by BIC; ``score_samples``
and ``predict_proba`` marginalise each row's missing entries.  On complete data the fit
is scikit-learn's ``GaussianMixture``; with missing entries it is the missing-data EM
of :func:`fit_gmm_missing` (Ghahramani & Jordan 1994), started from a
``GaussianMixture`` fit on mean-imputed data.  Rows with every entry missing carry no
information: ``fit`` drops them and ``score_samples`` gives them 0.0 (log 1).
"""
from __future__ import annotations

import math
import numbers
import warnings
from typing import Sequence

import numpy as np
from sklearn.base import BaseEstimator, DensityMixin
from sklearn.exceptions import ConvergenceWarning, NotFittedError
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_limits

from fusion.temporal.missing_em import (
    LOG_2PI,
    check_mixture_params,
    check_samples,
    fit_gmm_missing,
    logsumexp_cols,
    pattern_codes,
    precision_cholesky,
)

# Values accepted by GaussianMixture(init_params=...): passed through to the sklearn fit
# (complete data) or to the sklearn fit that initialises the missing-data EM.
ALLOWED_INIT_PARAMS = ("kmeans", "k-means++", "random", "random_from_data")


# --------------------------------------------------------------------------- helpers


def missingness_groups(observed: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Rows grouped by which dimensions they observe.

    ``observed`` is a bool array (n, d).  Returns ``[(obs_idx, rows), ...]`` with the
    observed dimension indices and the row indices of each pattern present, leaving out
    the all-missing pattern.
    """
    d = observed.shape[1]
    codes = pattern_codes(observed)
    present = np.flatnonzero(np.bincount(codes, minlength=1 << d))
    bits = np.arange(d)
    groups = []
    for code in present:
        if code == 0:
            continue
        obs_idx = np.flatnonzero((int(code) >> bits) & 1)
        groups.append((obs_idx, np.flatnonzero(codes == code)))
    return groups


_CHUNK = 4096  # columns per block in _log_gauss: the (k*p, chunk) temporaries stay in cache


def _log_gauss(
    Xo: np.ndarray,
    means_o: np.ndarray,
    prec_chol: np.ndarray,
    offset: np.ndarray | None = None,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """log N(x_o; mu_j, Sigma_j) (+ offset[j]) for every component j and row: (k, m).

    Same arithmetic as sklearn's ``_estimate_log_gaussian_prob`` (y = x U - mu U), with
    all components in one (k*p, p) x (p, chunk) product per block of rows (batched
    matmul/einsum miss BLAS on these tiny matrices, and whole-array temporaries fall out
    of cache; docs/benchmarks.md).  ``out`` (k, m) may be a view into a larger array."""
    m, p = Xo.shape
    k = means_o.shape[0]
    log_det = np.log(np.diagonal(prec_chol, axis1=-2, axis2=-1)).sum(axis=-1)  # (k,)
    u_all = np.swapaxes(prec_chol, 1, 2).reshape(k * p, p)  # rows: U_j^T stacked
    mu_u = np.einsum("kp,kpq->kq", means_o, prec_chol).reshape(k * p, 1)
    const = log_det - 0.5 * p * LOG_2PI
    if offset is not None:
        const = const + offset
    if out is None:
        out = np.empty((k, m))
    for start in range(0, m, _CHUNK):
        y = u_all @ Xo[start:start + _CHUNK].T
        y -= mu_u
        y *= y
        np.sum(y.reshape(k, p, -1), axis=1, out=out[:, start:start + _CHUNK])
    out *= -0.5
    out += const[:, None]
    return out


def _marginal(weights: np.ndarray, means: np.ndarray, covariances: np.ndarray, obs_idx: np.ndarray,
              where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mixture marginalised to the observed dimensions ``obs_idx`` (sub-vector of
    the means, sub-matrix of the covariances): ``(means_o, precision Cholesky of
    Sigma_oo, log weights)``, so that ``_log_gauss(X_o, *marginal)`` is
    log w_j + log N(x_o; marginal j), the per-pattern log-likelihood that fitting,
    the BIC and scoring all use."""
    cov_oo = covariances[:, obs_idx][:, :, obs_idx]
    return means[:, obs_idx], precision_cholesky(cov_oo, where), np.log(weights)


def _unsort(values: np.ndarray, order: np.ndarray | None) -> np.ndarray:
    """Rows of ``values`` (computed in the row order ``order``) back in input order."""
    if order is None:
        return values
    out = np.empty_like(values)
    out[order] = values
    return out


def n_free_parameters(n_components: int, n_features: int) -> int:
    """Free parameters of a full-covariance mixture (the BIC penalty count)."""
    k, d = n_components, n_features
    return (k - 1) + k * d + k * d * (d + 1) // 2


# ----------------------------------------------------------------------- the model


class TemporalGMM(DensityMixin, BaseEstimator):
    """Full-covariance GMM over time lags with missing entries; model order by BIC.

    Parameters (stored as given; validated in ``fit``)
    ----------
    n_components_range : sequence of int, default (1, 2, 3, 4)
        Candidate numbers of components; the one with the lowest BIC is kept (ties: the
        smaller).
    reg_covar : float, default 1e-3
        Added to covariance diagonals (s^2): a floor of ~32 ms standard deviation, finer
        than the recordings' timing (speech-hypothesis updates at ~1.2 Hz) yet enough to
        stop a component collapsing onto repeated, quantised lags.
    max_iter : int, default 300
    tol : float, default 1e-4
        EM stops when the mean observed-data log-likelihood changes by less than this.
    n_init : int, default 1
        Initialisations of the sklearn fit (the best is kept).
    init_params : str, default "kmeans"
        One of ``ALLOWED_INIT_PARAMS`` (passed to ``GaussianMixture``).
    random_state : int or None, default 0
        Seed for the sklearn initialisation (fixed by default: reproducible).
    min_samples_per_component : int or None, default None (= n_features + 1)
        A candidate with k components is tried only if the number of usable rows is at
        least ``k * min_samples_per_component`` (d + 1 points determine a full d-dim
        covariance); when none is left ``fit`` raises ValueError.

    Attributes (after ``fit`` or ``from_params``)
    ----------
    n_features_in_, n_components_ : int
    weights_ (k,), means_ (k, d), covariances_ (k, d, d) : ndarray
    bic_ : dict[int, float]
        BIC (observed-data log-likelihood) of each candidate fitted; {} from from_params.
    """

    def __init__(
        self,
        n_components_range: Sequence[int] = (1, 2, 3, 4),
        *,
        reg_covar: float = 1e-3,
        max_iter: int = 300,
        tol: float = 1e-4,
        n_init: int = 1,
        init_params: str = "kmeans",
        random_state: int | None = 0,
        min_samples_per_component: int | None = None,
    ):
        self.n_components_range = n_components_range
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.tol = tol
        self.n_init = n_init
        self.init_params = init_params
        self.random_state = random_state
        self.min_samples_per_component = min_samples_per_component

    # ---------------------------------------------------------------- validation

    def _candidates(self) -> list[int]:
        try:
            ks = [int(k) for k in self.n_components_range]
        except TypeError as exc:
            raise ValueError(
                f"TemporalGMM: n_components_range must be a sequence of ints, got "
                f"{self.n_components_range!r}"
            ) from exc
        if not ks or any(k < 1 for k in ks):
            raise ValueError(
                f"TemporalGMM: n_components_range must be non-empty positive ints, got "
                f"{self.n_components_range!r}"
            )
        return sorted(set(ks))

    def _validate_params(self) -> None:
        def need(ok: bool, what: str) -> None:
            if not ok:
                raise ValueError(f"TemporalGMM: {what}")

        need(isinstance(self.reg_covar, numbers.Real) and self.reg_covar >= 0,
             f"reg_covar must be >= 0, got {self.reg_covar!r}")
        need(isinstance(self.max_iter, numbers.Integral) and self.max_iter >= 1,
             f"max_iter must be an int >= 1, got {self.max_iter!r}")
        need(isinstance(self.tol, numbers.Real) and self.tol >= 0,
             f"tol must be >= 0, got {self.tol!r}")
        need(isinstance(self.n_init, numbers.Integral) and self.n_init >= 1,
             f"n_init must be an int >= 1, got {self.n_init!r}")
        need(self.init_params in ALLOWED_INIT_PARAMS,
             f"init_params must be one of {ALLOWED_INIT_PARAMS}, got {self.init_params!r}")
        m = self.min_samples_per_component
        need(m is None or (isinstance(m, numbers.Integral) and m >= 1),
             f"min_samples_per_component must be None or an int >= 1, got {m!r}")

    def _check_fitted(self) -> None:
        if not hasattr(self, "means_"):
            raise NotFittedError("TemporalGMM is not fitted: call fit() or from_params() first")

    # ---------------------------------------------------------------------- fit

    def _sklearn_gmm(self, k: int) -> GaussianMixture:
        return GaussianMixture(
            n_components=k,
            covariance_type="full",
            reg_covar=self.reg_covar,
            max_iter=self.max_iter,
            tol=self.tol,
            n_init=self.n_init,
            init_params=self.init_params,
            random_state=self.random_state,
        )

    def _fit_one(self, X: np.ndarray, k: int, has_missing: bool):
        if not has_missing:
            gm = self._sklearn_gmm(k).fit(X)  # its ConvergenceWarning is real news: let it out
            return gm.weights_, gm.means_, gm.covariances_
        # Initialise from sklearn on mean-imputed data; only a starting point, so its own
        # convergence does not matter.
        imputed = np.where(np.isnan(X), np.nanmean(X, axis=0), X)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            gm = self._sklearn_gmm(k).fit(imputed)
        res = fit_gmm_missing(
            X, gm.weights_, gm.means_, gm.covariances_,
            reg_covar=self.reg_covar, max_iter=self.max_iter, tol=self.tol,
        )
        if not res.converged:
            warnings.warn(
                f"TemporalGMM: missing-data EM with {k} components did not converge in "
                f"{self.max_iter} iterations (tol={self.tol}); increase max_iter or tol",
                ConvergenceWarning,
                stacklevel=3,
            )
        return res.weights, res.means, res.covariances

    def fit(self, X, y=None) -> "TemporalGMM":
        """Fit on X (n, d), NaN = missing.  Rows with every entry missing are dropped.

        Runs with BLAS/OpenMP limited to one thread: on a few thousand 3-D points the
        threads only add overhead (docs/benchmarks.md), and callers parallelise over
        folds instead."""
        with threadpool_limits(limits=1):
            return self._fit(X)

    def _fit(self, X) -> "TemporalGMM":
        self._validate_params()
        candidates = self._candidates()
        X = check_samples(X, "TemporalGMM.fit")
        observed = ~np.isnan(X)
        keep = observed.any(axis=1)
        X, observed = X[keep], observed[keep]
        n, d = X.shape
        if n == 0:
            raise ValueError("TemporalGMM.fit: no row has an observed entry")
        empty = np.flatnonzero(~observed.any(axis=0))
        if empty.size:
            raise ValueError(
                f"TemporalGMM.fit: dimension(s) {empty.tolist()} are missing (NaN) in every "
                "row; nothing can be learned about them (drop the column or add data)"
            )
        per = self.min_samples_per_component or d + 1
        feasible = [k for k in candidates if k * per <= n]
        if not feasible:
            raise ValueError(
                f"TemporalGMM.fit: {n} usable rows, but the smallest candidate "
                f"({candidates[0]} components) needs at least {candidates[0] * per} "
                f"(min_samples_per_component={per})"
            )
        has_missing = not observed.all()
        fits = {}
        bic = {}
        for k in feasible:
            fits[k] = w, m, c = self._fit_one(X, k, has_missing)
            ll = float(_weighted_log_prob_sum(X, observed, w, m, c))
            bic[k] = -2.0 * ll + n_free_parameters(k, d) * math.log(n)
        best = min(feasible, key=lambda k: (bic[k], k))
        self._set_state(*fits[best])
        self.bic_ = bic
        return self

    def _set_state(self, weights, means, covariances) -> None:
        self.weights_ = np.array(weights, dtype=float)
        self.means_ = np.array(means, dtype=float)
        self.covariances_ = np.array(covariances, dtype=float)
        self.n_components_, self.n_features_in_ = self.means_.shape
        self._marginals: dict[tuple[int, ...], tuple] = {}

    @classmethod
    def from_params(cls, weights, means, covariances, **params) -> "TemporalGMM":
        """A fitted model with the given parameters (``params`` go to ``__init__``)."""
        weights, means, covariances = check_mixture_params(
            weights, means, covariances, "TemporalGMM.from_params"
        )
        model = cls(**params)
        model._set_state(weights, means, covariances)
        model.bic_ = {}
        return model

    # ------------------------------------------------------------------ scoring

    def _marginal(self, obs_idx: np.ndarray):
        """(means_o, precision Cholesky of Sigma_oo, log weights) cached per pattern."""
        key = tuple(int(i) for i in obs_idx)
        hit = self._marginals.get(key)
        if hit is None:
            hit = _marginal(self.weights_, self.means_, self.covariances_, obs_idx, "TemporalGMM")
            self._marginals[key] = hit
        return hit

    def _weighted_log_prob(self, X: np.ndarray):
        """log w_j + log N(x_o; marginal j) as a (k, n) array whose COLUMNS ARE IN THE ORDER
        ``order`` (rows grouped by missingness pattern, so each pattern is a contiguous
        block: fancy-indexed gathers/scatters per pattern cost more than the maths), a
        mask (in that order) of rows observing anything (all-missing ones are left at 0),
        and ``order`` itself (None when it is the identity)."""
        n, d = X.shape
        observed = ~np.isnan(X)
        codes = pattern_codes(observed)
        counts = np.bincount(codes, minlength=1 << d)
        present = np.flatnonzero(counts)
        if present.size == 1:
            order, Xs = None, X
        else:
            # small unsigned codes: numpy's stable sort is a radix sort, O(n)
            order = np.argsort(codes, kind="stable")
            Xs = X[order]
        out = np.zeros((self.n_components_, n))
        any_obs = np.ones(n, dtype=bool)
        starts = np.concatenate(([0], np.cumsum(counts[present])))
        bits = np.arange(d)
        for code, start, stop in zip(present, starts[:-1], starts[1:]):
            if code == 0:
                any_obs[start:stop] = False
                continue
            obs_idx = np.flatnonzero((int(code) >> bits) & 1)
            block = Xs[start:stop]
            if obs_idx.size < d:
                block = block[:, obs_idx]
            _log_gauss(block, *self._marginal(obs_idx), out=out[:, start:stop])
        return out, any_obs, order

    def score_samples(self, X) -> np.ndarray:
        """Log density of each row's observed sub-vector (missing dims marginalised).

        Rows with every entry missing get 0.0 (log 1: no information)."""
        self._check_fitted()
        X = check_samples(X, "TemporalGMM.score_samples", self.n_features_in_)
        wlp, any_obs, order = self._weighted_log_prob(X)
        dens = logsumexp_cols(wlp)
        dens[~any_obs] = 0.0
        return _unsort(dens, order)

    def predict_proba(self, X) -> np.ndarray:
        """Responsibilities p(k | x_o), shape (n, k), from the observed sub-vector;
        all-missing rows get the mixture weights."""
        self._check_fitted()
        X = check_samples(X, "TemporalGMM.predict_proba", self.n_features_in_)
        wlp, any_obs, order = self._weighted_log_prob(X)
        resp = np.exp(wlp - logsumexp_cols(wlp)).T
        resp[~any_obs] = self.weights_
        return _unsort(resp, order)


def _weighted_log_prob_sum(X, observed, weights, means, covs) -> float:
    """Total observed-data log-likelihood (all rows observe something)."""
    total = 0.0
    for obs_idx, rows in missingness_groups(observed):
        wlp = _log_gauss(X[np.ix_(rows, obs_idx)], *_marginal(weights, means, covs, obs_idx, "TemporalGMM"))
        total += logsumexp_cols(wlp).sum()
    return total
