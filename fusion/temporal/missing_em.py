"""EM for a full-covariance Gaussian mixture with missing-at-random entries (NaN)
(Ghahramani & Jordan 1994), and the checks and numerics it shares with
:class:`fusion.temporal.gmm.TemporalGMM`, which fits with it.

``fit_gmm_missing(X, weights, means, covariances)`` runs EM from the given start and
returns a :class:`MissingEMResult`; on complete data it reproduces scikit-learn's
``GaussianMixture`` from the same initialisation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

LOG_2PI = math.log(2.0 * math.pi)


def check_samples(X: Any, where: str, n_features: int | None = None) -> np.ndarray:
    """Lag vectors as a 2-D float array (n_samples, n_features); NaN means missing,
    +-inf is an error (``where`` names the caller in messages)."""
    X = np.asarray(X, dtype=float)
    if X.ndim != 2:
        raise ValueError(f"{where}: X must be 2-D (n_samples, n_features), got shape {X.shape}")
    if n_features is not None and X.shape[1] != n_features:
        raise ValueError(
            f"{where}: X has {X.shape[1]} features but the model has {n_features}"
        )
    if np.isinf(X).any():
        raise ValueError(f"{where}: X contains +-inf; use NaN for a missing entry")
    return X


def pattern_codes(observed: np.ndarray) -> np.ndarray:
    """Bit-code of each row's observed dimensions (bit j set: dimension j observed)."""
    d = observed.shape[1]
    if d > 16:
        raise ValueError(f"temporal GMM: {d} dimensions is more than this supports (16)")
    codes = np.zeros(observed.shape[0], dtype=np.uint16)  # uint16: radix-sortable
    for j in range(d):  # column ops: an integer matmul would not use BLAS
        codes |= observed[:, j].astype(np.uint16) << np.uint16(j)
    return codes


def precision_cholesky(cov: np.ndarray, where: str) -> np.ndarray:
    """U with U U^T = inv(cov), stacked over the leading axis (as sklearn stores it)."""
    try:
        chol = np.linalg.cholesky(cov)
    except np.linalg.LinAlgError as exc:
        raise ValueError(
            f"{where}: a covariance matrix is not positive definite; increase reg_covar"
        ) from exc
    eye = np.broadcast_to(np.eye(cov.shape[-1]), cov.shape)
    return np.swapaxes(np.linalg.solve(chol, eye), -1, -2)


def logsumexp_cols(a: np.ndarray) -> np.ndarray:
    """logsumexp over axis 0 of a (k, n) array (k <= 4 components).  Not
    scipy.special.logsumexp, which is several times slower on these small shapes
    (docs/benchmarks.md, "logsumexp in the temporal GMM"); the tests score against scipy's."""
    if a.shape[0] == 1:
        return a[0].copy()
    top = a.max(axis=0)
    return np.log(np.exp(a - top).sum(axis=0)) + top


def check_mixture_params(weights, means, covariances, where: str):
    weights = np.asarray(weights, dtype=float)
    means = np.asarray(means, dtype=float)
    covariances = np.asarray(covariances, dtype=float)
    if weights.ndim != 1 or means.ndim != 2 or covariances.ndim != 3:
        raise ValueError(
            f"{where}: expected weights (k,), means (k, d), covariances (k, d, d); got "
            f"{weights.shape}, {means.shape}, {covariances.shape}"
        )
    k, d = means.shape
    if weights.shape != (k,) or covariances.shape != (k, d, d):
        raise ValueError(
            f"{where}: inconsistent shapes weights {weights.shape}, means {means.shape}, "
            f"covariances {covariances.shape}"
        )
    for name, arr in (("weights", weights), ("means", means), ("covariances", covariances)):
        if not np.isfinite(arr).all():
            raise ValueError(f"{where}: {name} contains non-finite values")
    if (weights <= 0).any() or abs(weights.sum() - 1.0) > 1e-6:
        raise ValueError(f"{where}: weights must be positive and sum to 1, got {weights}")
    if not np.allclose(covariances, np.swapaxes(covariances, 1, 2), rtol=1e-10, atol=1e-12):
        raise ValueError(f"{where}: covariances must be symmetric")
    precision_cholesky(covariances, where)  # raises if not positive definite
    return weights / weights.sum(), means, covariances


@dataclass(frozen=True)
class MissingEMResult:
    """Outcome of :func:`fit_gmm_missing`.  ``mean_log_likelihood`` is the observed-data
    log-likelihood per row of the parameters BEFORE the last M-step (sklearn's
    ``lower_bound_`` convention)."""

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    mean_log_likelihood: float
    n_iter: int
    converged: bool


def _pattern_blocks(X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rows grouped by missingness pattern once for all EM iterations: the row order
    (patterns contiguous), the patterns' observed masks (P, d), each row's pattern
    index (in that order) and the blocks' start offsets (P + 1,)."""
    observed = ~np.isnan(X)
    codes = pattern_codes(observed)
    order = np.argsort(codes, kind="stable")  # small unsigned codes: a radix sort
    present, first, counts = np.unique(codes[order], return_index=True, return_counts=True)
    bits = np.arange(X.shape[1])
    masks = ((present[:, None].astype(np.int64) >> bits) & 1).astype(bool)
    pattern = np.repeat(np.arange(len(present)), counts)
    return order, masks, pattern, np.append(first, len(X))


def fit_gmm_missing(
    X: np.ndarray,
    weights_init: np.ndarray,
    means_init: np.ndarray,
    covariances_init: np.ndarray,
    *,
    reg_covar: float = 1e-6,
    max_iter: int = 100,
    tol: float = 1e-3,
) -> MissingEMResult:
    """EM for a full-covariance Gaussian mixture with missing-at-random entries (NaN).

    Every row must observe at least one entry.  Defaults are sklearn's so that, on
    complete data and from the same initialisation, the result equals
    ``GaussianMixture(weights_init=..., means_init=..., precisions_init=...)``.
    Does not warn; check ``converged``.

    Vectorised over the missingness patterns (at most 2^d - 1): per pattern and
    component, the covariance padded to full size (Sigma_oo on the observed block,
    the identity on the missing one, zero between) has the marginal's precision
    Cholesky on the observed block and the identity elsewhere, so with the missing
    entries of x and mu set to 0 one (P, k) stack of d x d factorisations serves every
    row: the Mahalanobis terms, log-determinants, conditional means and conditional
    covariances of all patterns at once.  The same arithmetic as per pattern, summed
    in another order (rows grouped by pattern): results agree to rounding.
    """
    X = check_samples(X, "fit_gmm_missing")
    weights, means, covs = check_mixture_params(
        weights_init, means_init, covariances_init, "fit_gmm_missing"
    )
    n, d = X.shape
    if means.shape[1] != d:
        raise ValueError(f"fit_gmm_missing: means have {means.shape[1]} features, X has {d}")
    if not (~np.isnan(X)).any(axis=1).all():
        raise ValueError("fit_gmm_missing: every row must observe at least one entry")
    k = weights.shape[0]
    order, masks, pattern, starts = _pattern_blocks(X)
    Xs = X[order]
    seen = ~np.isnan(Xs)
    X0 = np.where(seen, Xs, 0.0)
    P = len(masks)
    both = (masks[:, :, None] & masks[:, None, :])[:, None]  # (P, 1, d, d) observed block
    gone = (~masks[:, :, None] & ~masks[:, None, :])[:, None]  # missing block
    pad = np.zeros((P, 1, d, d))
    pad[..., np.arange(d), np.arange(d)] = ~masks[:, None, :]
    half_log_2pi = 0.5 * masks.sum(axis=1)[:, None] * LOG_2PI  # (P, 1)
    any_missing = not seen.all()
    eye = np.eye(d)
    eps10 = 10 * np.finfo(float).eps  # sklearn's guard against empty components

    lower_bound = -np.inf
    converged = False
    n_iter = 0
    y = np.empty((n, k * d))
    for n_iter in range(1, max_iter + 1):
        prev = lower_bound
        # E-step: marginal log-likelihoods of every row under every component
        U = precision_cholesky(np.where(both, covs[None], 0.0) + pad, "fit_gmm_missing")  # (P, k, d, d)
        const = np.log(np.diagonal(U, axis1=-2, axis2=-1)).sum(axis=-1) - half_log_2pi + np.log(weights)
        mu_u = np.einsum("pkd,pkde->pke", np.where(masks[:, None, :], means[None], 0.0), U).reshape(P, k * d)
        u_all = np.swapaxes(U, 1, 2).reshape(P, d, k * d)  # x @ u_all[p]: (x U_j) for every j
        for p in range(P):
            a, b = starts[p], starts[p + 1]
            np.matmul(X0[a:b], u_all[p], out=y[a:b])
        y -= mu_u[pattern]
        wlp = -0.5 * np.square(y).reshape(n, k, d).sum(axis=2).T + const[pattern].T  # (k, n)
        log_norm = logsumexp_cols(wlp)
        lower_bound = log_norm.sum() / n
        resp = np.exp(wlp - log_norm).T  # (n, k)
        x_hat = np.broadcast_to(X0, (k, n, d))
        cond_cov_sum = np.zeros((k, d, d))
        if any_missing:
            # conditional means: mu + (S^-1 (x - mu)) Sigma on the missing entries, S^-1 (x - mu) = y U^T
            gain = np.swapaxes(U, -1, -2) @ covs[None]  # (P, k, d, d)
            z = np.einsum("nkd,nkde->nke", y.reshape(n, k, d), gain[pattern])
            x_hat = np.where(seen[None], X0[None], means[:, None, :] + np.swapaxes(z, 0, 1))
            # conditional covariances: Sigma_mm - Sigma_mo inv(Sigma_oo) Sigma_om on the missing block
            inv_oo = np.where(both, U @ np.swapaxes(U, -1, -2), 0.0)
            cond = np.where(gone, covs[None] - covs[None] @ inv_oo @ covs[None], 0.0)
            r_sum = np.add.reduceat(resp, starts[:-1], axis=0)  # (P, k)
            cond_cov_sum = np.einsum("pk,pkde->kde", r_sum, cond)
        # M-step (sklearn's _estimate_gaussian_parameters plus the conditional covariance)
        nk = resp.sum(axis=0) + eps10
        means = np.einsum("nk,knd->kd", resp, x_hat) / nk[:, None]
        covs = np.empty((k, d, d))
        for j in range(k):
            diff = x_hat[j] - means[j]
            covs[j] = (resp[:, j, None] * diff).T @ diff / nk[j]
            covs[j] += cond_cov_sum[j] / nk[j] + reg_covar * eye
        weights = nk / n
        weights /= weights.sum()
        if abs(lower_bound - prev) < tol:
            converged = True
            break
    return MissingEMResult(
        weights=weights,
        means=means,
        covariances=covs,
        mean_log_likelihood=float(lower_bound),
        n_iter=n_iter,
        converged=converged,
    )
