"""A plain per-row reference of the replay, independent of fusion.filter's code: a
dense transition matrix and filterpy.discrete_bayes.update for every row, and the
paper's decision protocol written out request by request.  The tests check the
batched replay and the live filter against it; bench/bench_filter.py times the
replay and BeliefFilter.step against it (a test helper, not part of the package:
no user-facing path uses it)."""
from __future__ import annotations

import numpy as np
from filterpy.discrete_bayes import update as fp_update


def transition_matrix(dt: float, rate: float, active: np.ndarray) -> np.ndarray:
    """Column-stochastic P(x_t | x_{t-dt}) of the uniform-jump chain over the active
    objects: stay exp(-lambda N_a/(N_a-1) dt) + the rest spread over all N_a."""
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


def reference_step(b, dt, rate, active, cont, disc):
    """One row: predict(dt/2), update(cont), predict(dt/2), update(disc), with a
    dense matrix and filterpy; an all-zero likelihood leaves the belief as it is."""
    P = transition_matrix(dt / 2, rate, active)
    for lik_log in (cont, disc):
        b = P @ b
        lik = np.exp(lik_log)
        if (lik * b).sum() > 0:
            b = fp_update(lik, b.copy())
    return b


def reference_replay(batch, threshold: float):
    """Beliefs (n_rows, N) after each row up to each request's last decision, and
    the attempts as (request, row, slot, voluntary, correct) tuples."""
    R, N = batch.active.shape
    beliefs = np.zeros((len(batch.t), N))
    attempts = []
    for r in range(R):
        active = batch.active[r].copy()
        b = active / active.sum()
        for k in range(batch.offsets[r], batch.offsets[r + 1]):
            b = reference_step(b, batch.dt[k], batch.rate[r], active, batch.cont[k], batch.disc[k])
            beliefs[k] = b
            last = k == batch.offsets[r + 1] - 1
            i = int(np.argmax(b))
            if b[i] >= threshold:
                attempts.append((r, k, i, True, i == batch.target[r]))
                if i == batch.target[r]:
                    break
                active[i] = False
                b = b * active
                b = b / b.sum() if b.sum() > 0 else b
            if last:
                if active.any():
                    j = int(np.argmax(np.where(active, b, -1)))
                    attempts.append((r, k, j, False, j == batch.target[r]))
                break
    return beliefs, attempts
