"""The discrete Bayes filter as small pure functions on log-beliefs.

Arrays may carry leading batch dimensions (..., N).  An excluded or padded object
has log-belief -inf and stays there: predict never moves mass onto it and update
never revives it.
"""
from __future__ import annotations

import numpy as np

NEG_INF = -np.inf


def switch_rate(stay_prob: float, n_objects: int, period_s: float = 1.0) -> float:
    """Rate lambda (1/s) of a uniform-jump chain whose stay probability over
    ``period_s`` is ``stay_prob`` when ``n_objects`` are candidates.

    P_stay(dt) = 1/N + (1 - 1/N) exp(-lambda N/(N-1) dt), the exact solution of the
    chain that jumps at rate lambda to one of the N-1 others uniformly.
    """
    if n_objects <= 1 or stay_prob >= 1.0:
        return 0.0
    floor = 1.0 / n_objects
    if stay_prob <= floor:
        raise ValueError(
            f"stay_prob={stay_prob} must exceed 1/N={floor:.3f} for N={n_objects} objects "
            "(below it the chain would prefer switching)"
        )
    beta = -np.log((stay_prob - floor) / (1.0 - floor)) / period_s
    return float(beta * (n_objects - 1) / n_objects)


def transition_matrix(dt: float, rate: float, active: np.ndarray) -> np.ndarray:
    """Column-stochastic P(x_t | x_{t-dt}) over the active objects (the dense form
    of :func:`predict`, for references and tests)."""
    active = np.asarray(active, dtype=bool)
    n = active.size
    na = int(active.sum())
    m = np.zeros((n, n))
    if na == 0:
        return m
    if na == 1 or rate == 0.0 or dt == 0.0:
        m[np.ix_(active, active)] = np.eye(na)
        return m
    decay = np.exp(-rate * na / (na - 1) * dt)
    block = np.full((na, na), (1.0 - decay) / na) + decay * np.eye(na)
    m[np.ix_(active, active)] = block
    return m


def predict(log_belief: np.ndarray, dt, rate: float, active: np.ndarray) -> np.ndarray:
    """Time update over dt seconds: b_i <- decay b_i + (1 - decay) / N_active.

    ``dt`` may be a scalar or an array broadcasting against the batch dimensions.
    Assumes ``log_belief`` is normalised over the active objects.
    """
    active = np.asarray(active, dtype=bool)
    na = active.sum(axis=-1)
    dt = np.asarray(dt, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        beta = np.where(na > 1, rate * na / np.maximum(na - 1, 1), 0.0)
        log_decay = -beta * dt  # log of exp(-beta dt)
        log_jump = np.log(-np.expm1(log_decay)) - np.log(np.maximum(na, 1))
    out = np.logaddexp(log_belief + log_decay[..., None], log_jump[..., None])
    # No jump at all (one active object, rate 0 or dt 0): keep the belief exactly.
    still = np.broadcast_to((log_decay == 0.0)[..., None], out.shape)
    out = np.where(still, log_belief, out)
    return np.where(active, out, NEG_INF)


def update(log_belief: np.ndarray, log_likelihood: np.ndarray) -> np.ndarray:
    """Observation update: normalise(belief * likelihood), in log space.

    If the likelihood is zero for every active object (all -inf), the observation
    carries no usable information and the belief is returned unchanged (it is
    never NaN).  Excluded objects (-inf belief) stay excluded.
    """
    post = log_belief + np.where(np.isneginf(log_belief), 0.0, log_likelihood)
    top = np.max(post, axis=-1, keepdims=True)
    dead = ~np.isfinite(top)
    safe_top = np.where(dead, 0.0, top)
    with np.errstate(divide="ignore", invalid="ignore"):
        lse = safe_top + np.log(np.sum(np.exp(post - safe_top), axis=-1, keepdims=True))
        normed = post - lse
    return np.where(dead, log_belief, normed)


def uniform(active: np.ndarray) -> np.ndarray:
    """Log of the uniform belief over the active objects."""
    active = np.asarray(active, dtype=bool)
    na = np.maximum(active.sum(axis=-1, keepdims=True), 1)
    return np.where(active, -np.log(na), NEG_INF)


def exclude(log_belief: np.ndarray, index) -> np.ndarray:
    """Belief with object ``index`` removed (set to 0) and the rest renormalised."""
    out = np.array(log_belief, dtype=float, copy=True)
    out[..., index] = NEG_INF
    return update(out, np.zeros_like(out))
