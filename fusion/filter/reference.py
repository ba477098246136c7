"""A plain per-row reference of the replay, independent of the batched code:
a dense transition matrix and filterpy.discrete_bayes.update for every row, and
the paper's decision protocol written out request by request.  The tests check
the batched replay and the live filter against it; bench/bench_filter.py times
the batched replay against it."""
from __future__ import annotations

import numpy as np
from filterpy.discrete_bayes import update as fp_update

from fusion.filter import bayes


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
            P = bayes.transition_matrix(batch.dt[k] / 2, batch.rate[r], active)
            for lik_log in (batch.cont[k], batch.disc[k]):
                b = P @ b
                lik = np.exp(lik_log)
                if (lik * b).sum() > 0:  # an all-zero likelihood leaves the belief as it is
                    b = fp_update(lik, b.copy())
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
