"""The discrete Bayes filter's predict and update, as small pure functions.

Beliefs are probabilities over a scene's objects, arrays (..., N) with any leading
batch dimensions (the requests of a replay; none for the live filter).  An excluded
or padded object (``active`` False) has belief 0 and keeps it.  Evidence comes as
log-likelihoods; :func:`scaled` turns them into likelihoods relative to each row's
best (the scaled forward recursion, Rabiner 1989), so nothing under- or overflows.

One step of the continuous-time filter over dt (Strang splitting, docs/model.md)::

    decay, jump = chain(decay_rate(rate, n_active), n_active, dt / 2)  # shaped (..., 1)
    p = step(p, decay, jump, active, cont, scaled(cont), disc, scaled(disc))

:mod:`fusion.filter.replay` runs it on all requests at once, and
:class:`fusion.filter.belief_filter.BeliefFilter` on one row.
"""
from __future__ import annotations

import numpy as np
from scipy.special import logsumexp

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


def decay_rate(rate, n_active):
    """The chain's decay rate lambda N_a / (N_a - 1) for ``n_active`` candidates (0
    with one or none: nothing to jump to)."""
    return np.where(n_active > 1, rate * n_active / np.maximum(n_active - 1, 1), 0.0)


def chain(beta, n_active, dt):
    """(decay, jump) of the chain over dt seconds: the predicted belief is
    decay * b + jump on the active objects.  ``beta`` is :func:`decay_rate`'s; all
    three are scalars or arrays shaped (..., 1), to broadcast against the beliefs."""
    decay = np.exp(-beta * dt)
    return decay, (1.0 - decay) / np.maximum(n_active, 1)


def predict(p: np.ndarray, decay, jump, active: np.ndarray) -> np.ndarray:
    """Time update: b_i <- decay b_i + jump on the active objects, 0 elsewhere
    (:func:`chain` gives decay and jump)."""
    return (decay * p + jump) * active


def scaled(log_lik: np.ndarray, real: np.ndarray | None = None) -> np.ndarray:
    """exp(log_lik - the row's best): likelihoods in (0, 1], each row's best at 1;
    a row whose likelihoods are all zero gives zeros.  ``real`` marks the objects
    that count for the best (None: all)."""
    if real is None:
        if log_lik.ndim == 1:  # one row (the live filter): fewer numpy calls
            top = np.maximum.reduce(log_lik)
            return np.exp(log_lik - top) if -np.inf < top < np.inf else np.exp(log_lik)
        top = np.max(log_lik, axis=-1, keepdims=True)
        top[~np.isfinite(top)] = 0.0
        return np.exp(log_lik - top)
    top = np.max(np.where(real, log_lik, NEG_INF), axis=-1, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    return np.exp(np.where(real, log_lik - top, NEG_INF))


def update(p: np.ndarray, lik: np.ndarray, log_lik: np.ndarray, active: np.ndarray, rows=None) -> np.ndarray:
    """Observation update: normalise(p * lik), with ``lik = scaled(log_lik)``.

    Where that product vanishes (every likelihood zero, or below the smallest
    double) the update is redone in log space (:func:`log_update`), so the result
    is exact; an observation with zero likelihood everywhere leaves the belief as
    it is.  Excluded objects stay 0.  With ``rows``, ``lik`` and ``log_lik`` hold
    many rows and p's are ``lik[rows]`` (the replay reads log_lik only where needed).
    """
    q = p * (lik if rows is None else lik[rows])
    if q.ndim == 1:  # one row (the live filter): fewer numpy calls
        s = np.add.reduce(q)
        if s > 1e-300:
            q /= s
            return q
        s = np.array([s])
    else:
        s = q.sum(axis=-1, keepdims=True)
    ok = s > 1e-300
    if ok.all():
        q /= s
        return q
    out = np.where(ok, q / np.where(ok, s, 1.0), p)
    bad = ~ok[..., 0]
    ll = log_lik[bad] if rows is None else log_lik[rows[bad]]
    out[bad] = np.exp(log_update(log(p[bad]), np.where(active[bad], ll, NEG_INF)))
    return out


def step(p, decay, jump, active, cont, lik_cont, disc, lik_disc, rows=None) -> np.ndarray:
    """One filter step: predict(dt/2); update(held continuous evidence ``cont``);
    predict(dt/2); update(discrete evidence ``disc``).  ``lik_*`` are
    ``scaled(cont)`` and ``scaled(disc)``; decay and jump the chain's over dt/2;
    ``rows`` as for :func:`update`."""
    p = update(predict(p, decay, jump, active), lik_cont, cont, active, rows)
    return update(predict(p, decay, jump, active), lik_disc, disc, active, rows)


def renormalise(p: np.ndarray, active: np.ndarray) -> np.ndarray:
    """The belief restricted to the active objects, normalised (zeros where no
    active object has any belief)."""
    q = p * active
    s = q.sum(axis=-1, keepdims=True)
    return q / np.where(s > 0, s, 1.0)


def uniform(active: np.ndarray) -> np.ndarray:
    """The uniform belief over the active objects."""
    return renormalise(np.ones(np.shape(active)), active)


def log(x: np.ndarray) -> np.ndarray:
    """log with log(0) = -inf and no floating-point warning."""
    return np.log(x, out=np.full(np.shape(x), NEG_INF), where=x > 0)


def log_update(log_belief: np.ndarray, log_likelihood: np.ndarray) -> np.ndarray:
    """:func:`update` on log-beliefs, exact however small the likelihoods.  Where the
    likelihood is zero for every object that still has belief, the belief is
    returned unchanged (never NaN)."""
    post = log_belief + log_likelihood
    dead = np.max(post, axis=-1) == NEG_INF
    if dead.any():
        keep = np.array(np.broadcast_to(log_belief, post.shape), dtype=float)
        ok = ~dead
        keep[ok] = log_update(keep[ok], np.broadcast_to(log_likelihood, post.shape)[ok])
        return keep
    return post - logsumexp(post, axis=-1, keepdims=True)
