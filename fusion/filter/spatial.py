"""Spatial observation likelihoods of head and hands (the paper's eq. for p(h|x)).

log p(z | x = i) = -(f(z) - p_i)^T Lambda (f(z) - p_i) with Lambda diagonal.  The
paper writes Sigma for the matrix in the exponent; it acts as a precision, and we
learn it as Lambda = diag(1 / (2 sigma_d^2)) from the maximum-likelihood variance
of a zero-mean Gaussian on the training residuals f(z) - p_target (every row where
the modality is observed; hands only while pointing).
"""
from __future__ import annotations

import numpy as np

MODALITIES = ("head", "left", "right")


def fit_precision(residuals: np.ndarray, min_sigma: float = 0.01) -> np.ndarray:
    """Diagonal precision (2,) from residuals (n, 2); NaN rows ignored.

    sigma_d^2 = mean_t r_td^2 (zero-mean Gaussian ML), floored at min_sigma^2;
    Lambda_d = 1 / (2 sigma_d^2).  With no residuals at all the modality is
    uninformative (precision 0).
    """
    r = np.asarray(residuals, dtype=float).reshape(-1, 2)
    r = r[np.isfinite(r).all(axis=1)]
    if len(r) == 0:
        return np.zeros(2)
    var = np.maximum(np.mean(r**2, axis=0), min_sigma**2)
    return 1.0 / (2.0 * var)


def spatial_loglik(points: np.ndarray, objects_xy: np.ndarray, precision: np.ndarray) -> np.ndarray:
    """(n, N) log-likelihoods of n mapped table points for N objects.

    A row whose point is NaN (unobserved, or a hand that is not pointing: the null
    gesture) is uninformative: 0 for every object.
    """
    points = np.asarray(points, dtype=float)
    d = points[:, None, :] - np.asarray(objects_xy, dtype=float)[None, :, :]
    ll = -np.einsum("nkd,d->nk", d * d, np.asarray(precision, dtype=float))
    ll[~np.isfinite(points).all(axis=1)] = 0.0
    return ll
