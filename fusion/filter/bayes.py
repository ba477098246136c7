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


def log(x: np.ndarray) -> np.ndarray:
    """log with log(0) = -inf and no floating-point warning (no errstate context,
    which costs more than the arithmetic on arrays this small)."""
    return np.log(x, out=np.full(np.shape(x), NEG_INF), where=x > 0)


def predict(log_belief: np.ndarray, dt, rate: float, active: np.ndarray) -> np.ndarray:
    """Time update over dt seconds: b_i <- decay b_i + (1 - decay) / N_active on the
    active objects, decay = exp(-rate N_a / (N_a - 1) dt).

    ``dt`` and ``rate`` may be scalars or arrays broadcasting against the batch
    dimensions.  ``log_belief`` must be normalised over the active objects (as
    every function here returns it), so exp(log_belief) <= 1 and the mixing is done
    on probabilities.  Without any jump (dt = 0, rate 0, one active object) the
    belief is returned exactly.
    """
    active = np.asarray(active, dtype=bool)
    na = active.sum(axis=-1)
    beta = np.where(na > 1, np.asarray(rate, dtype=float) * na / np.maximum(na - 1, 1), 0.0)
    decay = np.exp(-beta * np.asarray(dt, dtype=float))
    jump = (1.0 - decay) / np.maximum(na, 1)
    mixed = log(np.where(active, decay[..., None] * np.exp(log_belief) + jump[..., None], 0.0))
    still = jump == 0.0
    if np.any(still):
        mixed = np.where(still[..., None], np.where(active, log_belief, NEG_INF), mixed)
    return mixed


def update(log_belief: np.ndarray, log_likelihood: np.ndarray) -> np.ndarray:
    """Observation update: normalise(belief * likelihood), in log space.

    Log-likelihoods are finite or -inf (a likelihood of zero).  If the likelihood
    is zero for every object that still has belief (all -inf), the observation
    carries no usable information and the belief is returned unchanged (it is
    never NaN).  Excluded objects (-inf belief) stay excluded.
    """
    post = log_belief + log_likelihood
    top = np.max(post, axis=-1, keepdims=True)
    dead = top == NEG_INF
    if np.any(dead):
        keep = np.array(np.broadcast_to(log_belief, post.shape), dtype=float)
        if post.ndim == 1:
            return keep
        ok = ~dead[..., 0]
        keep[ok] = update(keep[ok], np.broadcast_to(log_likelihood, post.shape)[ok])
        return keep
    normed = post - top
    # log-sum-exp by hand, not scipy.special.logsumexp: on one scene's (16,) beliefs
    # scipy's costs ~57 us a call against ~3 us, and the live filter updates twice a row.
    return normed - np.log(np.exp(normed).sum(axis=-1, keepdims=True))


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
