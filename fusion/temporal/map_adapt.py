"""MAP adaptation of a temporal-prior GMM to one participant (Reynolds, Quatieri & Dunn
2000, Bayesian adaptation), with missing entries (NaN).

``MapAdapter(prior).accumulate(X)`` adds samples to sufficient statistics whose
responsibilities are always the PRIOR's; ``adapted()`` re-adapts the prior from all of
them at once, so adapting after requests A then B equals adapting on A+B (no chaining).
:func:`adapted_parameters` and :func:`grouped_statistics` do the same for many
statistics and relevances at once.  The formulas, and how missing entries are handled
(per-dimension and per-pair statistics, the centred covariance, the eigenvalue floor),
are in docs/model.md, "Online adaptation".
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.special import logsumexp

from fusion.config import ADAPTED_GMM_PARAMETERS
from fusion.temporal.gmm import TemporalGMM, missingness_groups
from fusion.temporal.missing_em import check_samples

ADAPTABLE_PARAMETERS = ADAPTED_GMM_PARAMETERS

LOG_2PI = math.log(2.0 * math.pi)


@dataclass(frozen=True)
class SufficientStatistics:
    """Accumulated statistics against the prior (k components, d dimensions).

    zeroth (k,): sum_t gamma_ti;  pair_counts (k, d, d): sum_t gamma_ti o_td o_te (its
    diagonal is n_id);  pair_first (k, d, d): sum_t gamma_ti o_td o_te x_td (its
    diagonal is the per-dimension first moment sum_t gamma_ti o_td x_td);  second
    (k, d, d): sum_t gamma_ti o_td o_te x_td x_te;  n_samples: samples observing
    anything (T).  o_td = 1 if sample t observes dimension d."""

    zeroth: np.ndarray
    pair_counts: np.ndarray
    pair_first: np.ndarray
    second: np.ndarray
    n_samples: int


def grouped_statistics(prior: TemporalGMM, X: np.ndarray, group: np.ndarray, n_groups: int) -> SufficientStatistics:
    """The statistics of the rows of X (n, d; NaN missing, each row observing
    something) against ``prior``, summed per group: every array gets a leading axis
    of ``n_groups`` (row t counts in ``group[t]``) and ``n_samples`` is the rows per
    group.  The one place the statistics are computed: :meth:`MapAdapter.accumulate`
    takes one group, the adaptation search one per request."""
    k, d = prior.means_.shape
    zeroth = np.zeros((n_groups, k))
    pairs, first, second = (np.zeros((n_groups, k, d, d)) for _ in range(3))
    count = np.zeros(n_groups)
    if len(X):
        gamma = prior.predict_proba(X)  # (n, k), against the prior, never an adapted model
        o = (~np.isnan(X)).astype(float)
        x0 = np.where(o > 0, X, 0.0)  # missing entries contribute nothing
        np.add.at(zeroth, group, gamma)
        np.add.at(pairs, group, gamma[:, :, None, None] * (o[:, :, None] * o[:, None, :])[:, None])
        np.add.at(first, group, gamma[:, :, None, None] * (x0[:, :, None] * o[:, None, :])[:, None])
        np.add.at(second, group, gamma[:, :, None, None] * (x0[:, :, None] * x0[:, None, :])[:, None])
        np.add.at(count, group, 1.0)
    return SufficientStatistics(zeroth, pairs, first, second, count)


def default_covariance_floor(prior: TemporalGMM) -> float:
    """The smaller of the prior's ``reg_covar`` and its covariances' smallest
    eigenvalue: an adapted covariance is never floored above what the prior has."""
    return min(float(prior.reg_covar), float(np.linalg.eigvalsh(prior.covariances_).min()))


def adapted_parameters(weights, means, covariances, stats: SufficientStatistics, relevance, adapt: Sequence[str],
                       covariance_floor: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(weights, means, covariances) of the prior (k,), (k, d), (k, d, d) adapted with
    ``stats`` (the module's formulas), as a pure function.

    Broadcasts over leading axes: the statistics' arrays may carry leading axes
    (..., k, d, d) and ``relevance`` be an array broadcastable to those leading
    axes, so one call adapts a prior for many relevance factors and many sets of
    statistics at once (the adaptation search scores every candidate this way).
    ``stats.n_samples`` may then be an array of the leading shape; where it is 0
    the result is the prior."""
    w, mu, sigma = (np.asarray(a, dtype=float) for a in (weights, means, covariances))
    pairs = np.asarray(stats.pair_counts, dtype=float)
    r = np.asarray(relevance, dtype=float)
    k, d = mu.shape
    lead = np.broadcast_shapes(pairs.shape[:-3], r.shape)

    def alpha(n, extra):
        # n / (n + r); with r = inf this is 0 (inf arithmetic, no warning)
        return n / (n + r.reshape(r.shape + (1,) * extra))

    n_d = np.diagonal(pairs, axis1=-2, axis2=-1)  # (..., k, d)
    new_mu = np.broadcast_to(mu, lead + (k, d))
    if "means" in adapt:
        a = alpha(n_d, 2)
        first = np.diagonal(np.asarray(stats.pair_first, dtype=float), axis1=-2, axis2=-1)
        mean_x = np.divide(first, n_d, out=np.broadcast_to(mu, first.shape).copy(), where=n_d > 0)
        new_mu = a * mean_x + (1.0 - a) * mu

    new_w = np.broadcast_to(w, lead + (k,))
    if "weights" in adapt:
        zeroth = np.asarray(stats.zeroth, dtype=float)
        a = alpha(zeroth, 1)
        n = np.asarray(stats.n_samples, dtype=float).reshape(np.shape(stats.n_samples) + (1,))
        raw = a * np.divide(zeroth, n, out=np.zeros(np.broadcast_shapes(zeroth.shape, n.shape)), where=n > 0) \
            + (1.0 - a) * w
        new_w = raw / raw.sum(axis=-1, keepdims=True)

    new_sigma = np.broadcast_to(sigma, lead + (k, d, d))
    if "covariances" in adapt:
        a = alpha(pairs, 3)
        seen = pairs > 0
        zeros = np.zeros_like(pairs)
        e_xx = np.divide(np.asarray(stats.second, dtype=float), pairs, out=zeros.copy(), where=seen)
        e_xd = np.divide(np.asarray(stats.pair_first, dtype=float), pairs, out=zeros.copy(), where=seen)  # E_de[x_d]
        e_xe = np.swapaxes(e_xd, -2, -1)  # E_de[x_e]
        m_d, m_e = new_mu[..., :, None], new_mu[..., None, :]
        centred = e_xx - e_xd * m_e - m_d * e_xe + m_d * m_e
        off = mu - new_mu
        prior_part = sigma + off[..., :, None] * off[..., None, :]
        new_sigma = np.where(seen, a * centred, 0.0) + (1.0 - a) * prior_part
        new_sigma = positive_definite(new_sigma, covariance_floor)
    return np.array(new_w), np.array(new_mu), np.array(new_sigma)


def positive_definite(sigma: np.ndarray, floor: float) -> np.ndarray:
    """Symmetrised covariances (..., d, d) with eigenvalues below ``floor`` raised to
    it; a matrix whose eigenvalues are all at or above the floor is only symmetrised."""
    sigma = 0.5 * (sigma + np.swapaxes(sigma, -2, -1))
    vals, vecs = np.linalg.eigh(sigma)
    low = vals.min(axis=-1) < floor
    if not low.any():
        return sigma
    fixed = (vecs * np.maximum(vals, floor)[..., None, :]) @ np.swapaxes(vecs, -2, -1)
    fixed = 0.5 * (fixed + np.swapaxes(fixed, -2, -1))
    return np.where(low[..., None, None], fixed, sigma)


def stacked_log_density(weights, means, covariances, X, index=None) -> np.ndarray:
    """log p(x_o) of each row of X (m, d) under mixtures stacked along leading axes:
    weights (S, P, k), means (S, P, k, d), covariances (S, P, k, d, d); missing
    entries (NaN) are marginalised, a row with nothing observed gets 0.  Row t is
    scored by the mixtures ``[:, index[t]]`` (index: (m,) ints into P; None: P = 1).
    Returns (S, m).  It equals ``TemporalGMM.from_params(...).score_samples`` per
    mixture (tested), at a fraction of the cost for many small mixtures."""
    X = np.asarray(X, dtype=float)
    w, mu, sigma = (np.asarray(a, dtype=float) for a in (weights, means, covariances))
    m, d = X.shape
    S = w.shape[0]
    index = np.zeros(m, dtype=np.int64) if index is None else np.asarray(index, dtype=np.int64)
    out = np.zeros((S, m))
    observed = ~np.isnan(X)
    log_w = np.log(w)
    for obs_idx, rows in missingness_groups(observed):
        p = obs_idx.size
        chol = np.linalg.cholesky(sigma[..., obs_idx[:, None], obs_idx[None, :]])  # (S, P, k, p, p)
        # inverse factors once per mixture, then gathered per row (rows outnumber mixtures)
        inv = np.linalg.solve(chol, np.broadcast_to(np.eye(p), chol.shape))
        log_det = np.log(np.diagonal(chol, axis1=-2, axis2=-1)).sum(axis=-1)  # (S, P, k)
        at = index[rows]
        diff = X[np.ix_(rows, obs_idx)][None, :, None, :] - mu[:, at][..., obs_idx]  # (S, n, k, p)
        z = np.einsum("snkij,snkj->snki", inv[:, at], diff)
        comp = log_w[:, at] - 0.5 * (z * z).sum(axis=-1) - log_det[:, at] - 0.5 * p * LOG_2PI
        out[:, rows] = logsumexp(comp, axis=-1)
    return out


class MapAdapter:
    """Accumulates a participant's samples and gives the MAP-adapted prior.

    Parameters
    ----------
    prior : TemporalGMM (fitted)
        The population model; never modified.
    relevance : float, default 16.0
        Reynolds' relevance factor r > 0 (``math.inf`` keeps the prior).
    adapt : sequence of str, default ("means",)
        Which parameters to adapt, a non-empty subset of ``ADAPTABLE_PARAMETERS``.
    covariance_floor : float or None, default None
        Smallest eigenvalue allowed in an adapted covariance; None: the smaller of the
        prior's ``reg_covar`` and the prior covariances' own smallest eigenvalue (so
        the prior itself is never altered).
    """

    def __init__(
        self,
        prior: TemporalGMM,
        relevance: float = 16.0,
        adapt: Sequence[str] = ("means",),
        *,
        covariance_floor: float | None = None,
    ):
        if not isinstance(prior, TemporalGMM) or not hasattr(prior, "means_"):
            raise ValueError("MapAdapter: prior must be a fitted TemporalGMM")
        if not isinstance(relevance, numbers.Real) or not relevance > 0:
            raise ValueError(f"MapAdapter: relevance must be a number > 0, got {relevance!r}")
        if isinstance(adapt, str):
            raise ValueError(f"MapAdapter: adapt must be a sequence of names, got the string {adapt!r}")
        adapt = tuple(adapt)
        unknown = [a for a in adapt if a not in ADAPTABLE_PARAMETERS]
        if unknown or not adapt or len(set(adapt)) != len(adapt):
            raise ValueError(
                f"MapAdapter: adapt must be a non-empty subset of {ADAPTABLE_PARAMETERS} "
                f"without repeats, got {adapt!r}"
            )
        if covariance_floor is None:
            covariance_floor = default_covariance_floor(prior)
        if not isinstance(covariance_floor, numbers.Real) or not covariance_floor > 0:
            raise ValueError(
                f"MapAdapter: covariance_floor must be > 0, got {covariance_floor!r}"
            )
        self.prior = prior
        self.relevance = float(relevance)
        self.adapt = tuple(a for a in ADAPTABLE_PARAMETERS if a in adapt)  # canonical order
        self.covariance_floor = float(covariance_floor)
        self.reset()

    # ---------------------------------------------------------------- statistics

    def reset(self) -> "MapAdapter":
        """Forget every accumulated sample."""
        k, d = self.prior.means_.shape
        self._zeroth = np.zeros(k)
        self._pairs = np.zeros((k, d, d))
        self._pair_first = np.zeros((k, d, d))
        self._second = np.zeros((k, d, d))
        self.n_samples_ = 0
        return self

    def accumulate(self, X) -> "MapAdapter":
        """Add samples X (n, d), NaN = missing; responsibilities against the prior."""
        X = check_samples(X, "MapAdapter.accumulate", self.prior.n_features_in_)
        observed = ~np.isnan(X)
        X = X[observed.any(axis=1)]
        if X.shape[0] == 0:
            return self
        s = grouped_statistics(self.prior, X, np.zeros(len(X), np.intp), 1)
        self._zeroth += s.zeroth[0]
        self._pairs += s.pair_counts[0]
        self._pair_first += s.pair_first[0]
        self._second += s.second[0]
        self.n_samples_ += int(X.shape[0])
        return self

    def statistics(self) -> SufficientStatistics:
        return SufficientStatistics(
            zeroth=self._zeroth.copy(),
            pair_counts=self._pairs.copy(),
            pair_first=self._pair_first.copy(),
            second=self._second.copy(),
            n_samples=self.n_samples_,
        )

    # ------------------------------------------------------------------ adapt

    def adapted(self) -> TemporalGMM:
        """The prior adapted with every sample accumulated so far (a new model)."""
        prior = self.prior
        r_params = prior.get_params()
        if self.n_samples_ == 0:
            return TemporalGMM.from_params(prior.weights_, prior.means_, prior.covariances_, **r_params)
        w, mu, sigma = adapted_parameters(prior.weights_, prior.means_, prior.covariances_, self.statistics(),
                                          self.relevance, self.adapt, self.covariance_floor)
        return TemporalGMM.from_params(w, mu, sigma, **r_params)
