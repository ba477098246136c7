"""The batched replay's inner loop compiled with numba, where numba is installed
(``pip install 'mrfetch[numba]'``); :mod:`fusion.filter.replay` uses it when it can
and its numpy loop otherwise (``MRFETCH_NUMBA=0`` in the environment forces the
numpy loop).

The kernel is the numpy loop's arithmetic written per request, bit for bit
(tests/fusion/test_filter_core.py checks it): the same operations in the same order
on each request's row, with numpy's pairwise summation of a row written out
(:func:`_row_sum`).  Exponentials and logarithms stay with numpy, whose exp and log
can differ from the C library's in the last bit: the chain's decay factors are
computed by numpy for whole requests, and the rare steps that need exp or log (a
wrong guess changes the decay of the rest of its request; a row whose scaled
likelihood product vanishes takes :func:`fusion.filter.bayes.update`'s log-space
step) pause the request, numpy does that step, and the kernel resumes.  The attempt
log is put back into the numpy loop's order at the end.

numba compiles the kernel once and caches it on disk (``cache=True``): the first
replay after installing (or changing this file) pays the compilation, later
processes load it (docs/benchmarks.md).
"""
from __future__ import annotations

import importlib.util
import os

import numpy as np

from fusion.filter import bayes

RUNNING, NEED_LOG, NEED_DECAY = 0, 1, 2
# optional (mrfetch[numba]); MRFETCH_NUMBA=0 turns the compiled loop off
_NUMBA = importlib.util.find_spec("numba") is not None and os.environ.get("MRFETCH_NUMBA", "1") != "0"
_compiled = None


def available() -> bool:
    """Whether numba is installed (the compiled replay runs)."""
    return _NUMBA


def _row_sum(a, n):  # pragma: no cover - compiled
    """numpy's pairwise sum of a contiguous row of n <= 128 doubles (as q.sum(axis=1))."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i]
        return res
    r0, r1, r2, r3, r4, r5, r6, r7 = a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]
    i = 8
    while i < n - (n % 8):
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[i]
        i += 1
    return res


def _argmax(a, n):  # pragma: no cover - compiled
    best = 0
    for i in range(1, n):
        if a[i] > a[best]:
            best = i
    return best


def _kernel(starts, L, thr, target, rate, Lc, Ld, t, dec, dec_base, p_all, active, na, beta, pos, phase, done,
            status, att, att_t, att_belief, n_att, beliefs, record):  # pragma: no cover - compiled
    """Advance every running request until it ends or pauses (status NEED_LOG at a
    vanished update, NEED_DECAY after a wrong guess).  ``att`` rows: (step, 0 =
    voluntary / 1 = forced, position, slot, correct)."""
    V, N = p_all.shape
    q = np.empty(N)
    pf = np.empty(N)
    for j in range(V):
        if done[j] or status[j] != RUNNING:
            continue
        p = p_all[j]
        act = active[j]
        k = pos[j]
        while k < L[j]:
            row = starts[j] + k
            if phase[j] < 2:
                decay = dec[dec_base[j] + k]
                jump = (1.0 - decay) / max(na[j], 1)
                lik = Lc if phase[j] == 0 else Ld
                for i in range(N):
                    p[i] = (decay * p[i] + jump) * (1.0 if act[i] else 0.0)
                for i in range(N):
                    q[i] = p[i] * lik[row, i]
                s = _row_sum(q, N)
                if not s > 1e-300:
                    status[j] = NEED_LOG  # numpy's log-space update, then phase + 1
                    pos[j] = k
                    break
                for i in range(N):
                    p[i] = q[i] / s
                phase[j] += 1
                continue
            # decision at the end of row k
            if record:
                for i in range(N):
                    beliefs[row, i] = p[i]
            best = _argmax(p, N)
            pbest = p[best]
            last = k + 1 == L[j]
            if pbest >= thr[j]:
                ok = best == target[j]
                a = n_att[0]
                att[a, 0], att[a, 1], att[a, 2], att[a, 3], att[a, 4] = k, 0, j, best, ok
                att_t[a], att_belief[a] = t[row], pbest
                n_att[0] = a + 1
                if ok:
                    done[j] = True
                else:
                    act[best] = False
                    for i in range(N):
                        q[i] = p[i] * (1.0 if act[i] else 0.0)
                    s = _row_sum(q, N)
                    if not s > 0:
                        s = 1.0
                    for i in range(N):
                        p[i] = q[i] / s
                    na[j] -= 1
                    beta[j] = rate[j] * na[j] / max(na[j] - 1, 1) if na[j] > 1 else 0.0
            if last and not done[j]:
                has = False
                for i in range(N):
                    pf[i] = p[i] if act[i] else -1.0
                    has = has or act[i]
                if has:
                    slot = _argmax(pf, N)
                    a = n_att[0]
                    att[a, 0], att[a, 1], att[a, 2], att[a, 3], att[a, 4] = k, 1, j, slot, slot == target[j]
                    att_t[a], att_belief[a] = t[row], pf[slot]
                    n_att[0] = a + 1
                done[j] = True
            phase[j] = 0
            k += 1
            if done[j]:
                break
            if pbest >= thr[j]:  # a wrong guess: the rest of the request decays at the new rate
                status[j] = NEED_DECAY
                pos[j] = k
                break
        if status[j] == RUNNING:
            pos[j] = k


def _compile():
    """The kernel compiled (or loaded from numba's on-disk cache) on first use."""
    global _compiled, _row_sum, _argmax
    if _compiled is None:
        # numba deferred on purpose: an optional dependency, ~0.2 s to import, and only
        # the batched replay needs it (not the live filter of mrfetch demo).
        import numba

        _row_sum = numba.njit(cache=True, inline="always")(_row_sum)
        _argmax = numba.njit(cache=True, inline="always")(_argmax)
        _compiled = numba.njit(cache=True)(_kernel)
    return _compiled


def run(starts, L, threshold, target, rate, Lc, Ld, cont, disc, t, dt, p_all, active, na, beta, beliefs=None):
    """The replay loop over requests in sorted order (the arrays of
    fusion.filter.replay's numpy loop, modified in place: ``p_all``, ``active``,
    ``na``, ``beta``); returns the attempt log (position, t, slot, belief, voluntary,
    correct) in the numpy loop's order."""
    V, N = p_all.shape
    L = np.ascontiguousarray(L, np.int64)
    starts = np.ascontiguousarray(starts, np.int64)
    # decay factors as the numpy loop computes them: exp(-beta * (0.5 * dt)), per row of each request
    dec_base = np.cumsum(L) - L  # decay of position j's local row k: dec[dec_base[j] + k]
    row_index = np.repeat(starts - dec_base, L) + np.arange(L.sum())
    dec = np.exp(-np.repeat(beta, L) * (0.5 * dt[row_index]))
    pos = np.zeros(V, np.int64)
    phase = np.zeros(V, np.int64)
    done = L == 0
    status = np.zeros(V, np.int64)
    att = np.zeros((V * (N + 1), 5), np.int64)
    att_t = np.zeros(V * (N + 1))
    att_belief = np.zeros(V * (N + 1))
    n_att = np.zeros(1, np.int64)
    record = beliefs is not None
    out = beliefs if record else np.zeros((1, N))
    kernel = _compile()
    while True:
        kernel(starts, L, threshold, target, rate, Lc, Ld, t, dec, dec_base, p_all, active, na, beta, pos, phase,
                done, status, att, att_t, att_belief, n_att, out, record)
        logs = np.flatnonzero(status == NEED_LOG)
        decays = np.flatnonzero(status == NEED_DECAY)
        if not (logs.size or decays.size):
            break
        if logs.size:  # bayes.update where the scaled product vanished: its exact log-space step
            rows = starts[logs] + pos[logs]
            first = (phase[logs] == 0)[:, None]
            p_all[logs] = bayes.update(p_all[logs], np.where(first, Lc[rows], Ld[rows]),
                                       np.where(first, cont[rows], disc[rows]), active[logs])
            phase[logs] += 1
        if decays.size:  # the rest of each such request, at its new rate
            lens = L[decays] - pos[decays]
            first = np.cumsum(lens) - lens
            rows = np.repeat(starts[decays] + pos[decays] - first, lens) + np.arange(lens.sum())
            dec_base[decays] = len(dec) + first - pos[decays]
            dec = np.concatenate([dec, np.exp(-np.repeat(beta[decays], lens) * (0.5 * dt[rows]))])
        status[:] = RUNNING
    n = int(n_att[0])
    att, att_t, att_belief = att[:n], att_t[:n], att_belief[:n]
    order = np.lexsort((att[:, 2], att[:, 1], att[:, 0]))  # the numpy loop's order: step, voluntary first, position
    att, att_t, att_belief = att[order], att_t[order], att_belief[order]
    return att[:, 2], att_t, att[:, 3], att_belief, att[:, 1] == 0, att[:, 4].astype(bool)
