"""Batched replay: many requests through the filter at once, with decisions.

Requests are stacked along a batch axis (R, N) and advanced one row per step; a
request that has ended or been resolved simply stops changing.  Per step k every
live request takes :func:`fusion.filter.bayes.step` (predict(dt/2); update(held
continuous evidence); predict(dt/2); update(discrete evidence of row k)) and then
the decision rule of :mod:`fusion.filter.decision`: a voluntary guess at the
threshold, a wrong guess excluded, a forced guess at the request's last row.  The
first attempt of this multiple-attempt replay is exactly the first-attempt
protocol, so one replay serves both.  Where numba is installed the loop runs
compiled (:mod:`fusion.filter.replay_kernel`, bit for bit the same results).

    result = replay(batch, threshold=0.85)
    result.first_correct, result.multi_time, result.attempts["slot"]
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from fusion.config import DEFAULT_THRESHOLD
from fusion.filter import bayes, decision, replay_kernel


@dataclass
class ReplayBatch:
    """Everything the filter needs for a set of requests, rows concatenated.

    offsets (R+1,) delimit request rows; dt[k] = t[k] - t[k-1] within a request (0
    at a request's first row); cont[k] is the continuous evidence held over the
    interval that ends at row k (already weighted by its duration); disc[k] the
    discrete evidence (speech words, temporal priors) arriving at row k; active
    (R, N) marks real objects (padding is False); target (R,) the slot of the
    target; onset (R,) the speech onset time; rate the chain's switch rate per
    request (1/s).
    """

    participant_id: np.ndarray
    request_id: np.ndarray
    offsets: np.ndarray
    t: np.ndarray
    dt: np.ndarray
    cont: np.ndarray
    disc: np.ndarray
    active: np.ndarray
    target: np.ndarray
    onset: np.ndarray
    rate: np.ndarray
    object_ids: np.ndarray  # (R, N) str, '' for padding

    def __len__(self) -> int:
        return len(self.target)

    @property
    def lengths(self) -> np.ndarray:
        return np.diff(self.offsets)

    def with_disc(self, extra: np.ndarray) -> "ReplayBatch":
        """A copy whose discrete evidence has ``extra`` added (same shape)."""
        out = ReplayBatch(**{k: getattr(self, k) for k in self.__dataclass_fields__})
        out.disc = self.disc + extra
        return out


@dataclass
class ReplayResult:
    """Per-request outcomes of both protocols plus the attempt log."""

    attempts: dict[str, np.ndarray]
    first_correct: np.ndarray
    first_time: np.ndarray  # s from speech onset (>= 0)
    first_voluntary: np.ndarray
    multi_correct: np.ndarray
    multi_time: np.ndarray
    n_attempts: np.ndarray
    final_belief: np.ndarray  # (R, N) probabilities at the end of each request


def replay(
    batch: ReplayBatch,
    threshold: float = DEFAULT_THRESHOLD,
    busy_time: Callable[[int, int], float] | None = None,
    record_beliefs: bool = False,
) -> ReplayResult | tuple[ReplayResult, np.ndarray]:
    """Replay every request of ``batch`` with the multiple-attempt protocol.

    ``busy_time(r, slot)``, if given, is how long the robot is busy after a wrong
    guess of request r (planning plus showing the preview): no new voluntary
    decision is taken before it has passed, though evidence keeps being fused.
    With ``record_beliefs`` the (n_rows, N) beliefs after each row are returned too.

    The likelihoods of every row are scaled once (:func:`fusion.filter.bayes.scaled`),
    so each step needs no exp or log; the results equal the per-row filterpy
    reference (tests/fusion/filter_reference.py) to 1e-9.
    """
    results, beliefs = _replay(batch, [float(threshold)], busy_time, record_beliefs)
    return (results[0], beliefs) if record_beliefs else results[0]


def replay_thresholds(batch: ReplayBatch, thresholds, busy_time: Callable[[int, int], float] | None = None,
                      ) -> list[ReplayResult]:
    """:func:`replay` at each of ``thresholds``, all in one pass: every request runs
    once per threshold side by side in one batch (they share the evidence rows), so
    a sweep of T thresholds costs one replay's steps on T times wider arrays instead
    of T replays.  Each row's arithmetic is the same as in :func:`replay`, so each
    result equals ``replay(batch, threshold, busy_time)`` bit for bit."""
    return _replay(batch, [float(t) for t in thresholds], busy_time, False)[0]


def _replay(batch: ReplayBatch, thresholds: list[float], busy_time, record_beliefs: bool):
    R, N = batch.active.shape
    T = len(thresholds)
    lengths = batch.lengths
    # Requests sorted by length (longest first), each once per threshold: the
    # requests still running at step k are then a prefix, so every step works on
    # slices.  Virtual request v = i * R + r is request r at threshold i.
    request_of = np.tile(np.arange(R), T)
    virtual = np.argsort(-lengths[request_of], kind="stable")  # sorted position -> v
    order = request_of[virtual]  # sorted position -> request
    threshold = np.repeat(np.asarray(thresholds, float), R)[virtual]
    L = lengths[order]
    starts = batch.offsets[:-1][order]
    active = batch.active[order].copy()
    target = batch.target[order]
    rate = np.asarray(batch.rate, dtype=float)[order]
    real_rows = None if batch.active.all() else np.repeat(batch.active, lengths, axis=0)
    Lc = bayes.scaled(batch.cont, real_rows)
    Ld = bayes.scaled(batch.disc, real_rows)
    V = len(order)
    p_all = active / np.maximum(active.sum(axis=1, keepdims=True), 1)
    done = L == 0
    blocked_until = np.full(V, -np.inf)
    na = active.sum(axis=1)
    beta = bayes.decay_rate(rate, na)
    beliefs = np.zeros((len(batch.t), N)) if record_beliefs else None
    if busy_time is None and replay_kernel.available():
        position, *log = replay_kernel.run(starts, L, threshold, target, rate, Lc, Ld, batch.cont, batch.disc,
                                           batch.t, batch.dt, p_all, active, na, beta, beliefs)
    else:
        position, *log = _numpy_loop(batch, starts, L, threshold, target, rate, Lc, Ld, p_all, active, na, beta,
                                     done, blocked_until, order, busy_time, beliefs)
    made = virtual[position]
    arr = dict(zip(("t", "slot", "belief", "voluntary", "correct"), log))
    final = np.empty((V, N))
    final[virtual] = p_all
    results = []
    for i in range(T):
        mine = (made >= i * R) & (made < (i + 1) * R)
        log = {"request": made[mine] - i * R, **{k: v[mine] for k, v in arr.items()}}
        results.append(_summarise(log, batch, R, final[i * R:(i + 1) * R]))
    return results, beliefs


def _numpy_loop(batch, starts, L, threshold, target, rate, Lc, Ld, p_all, active, na, beta, done, blocked_until,
                order, busy_time, beliefs):
    """The replay loop in numpy: all requests advance one row per step
    (:func:`fusion.filter.bayes.step`, then :mod:`fusion.filter.decision`).
    Returns the attempt log (position, t, slot, belief, voluntary, correct) in time
    order."""
    att = {k: [] for k in ("request", "t", "slot", "belief", "voluntary", "correct")}
    max_len = int(L.max()) if len(L) else 0
    n_live = np.searchsorted(-L, -np.arange(max_len), side="left")  # requests with length > k
    for k in range(max_len):
        m = int(n_live[k])
        rows = starts[:m] + k
        live = ~done[:m]
        if not live.any():
            continue
        act = active[:m]
        decay, jump = bayes.chain(beta[:m, None], na[:m, None], 0.5 * batch.dt[rows][:, None])
        p = bayes.step(p_all[:m], decay, jump, act, batch.cont, Lc, batch.disc, Ld, rows)
        p_all[:m] = np.where(live[:, None], p, p_all[:m])
        p = p_all[:m]
        if beliefs is not None:
            beliefs[rows[live]] = p[live]
        t_now = batch.t[rows]
        best, pbest, vol = decision.commit(p, threshold[:m], live & (t_now >= blocked_until[:m]))
        if vol.any():
            j = np.flatnonzero(vol)
            ok = best[j] == target[j]
            _log(att, j, t_now[j], best[j], pbest[j], True, ok)
            done[j[ok]] = True
            wrong = j[~ok]
            if wrong.size:
                p_all[wrong], active[wrong] = decision.exclude(p_all[wrong], active[wrong], best[wrong])
                na[wrong] -= 1
                beta[wrong] = bayes.decay_rate(rate[wrong], na[wrong])
                if busy_time is not None:
                    for r in wrong:
                        blocked_until[r] = t_now[r] + float(busy_time(int(order[r]), int(best[r])))
        forced = np.flatnonzero(live & (L[:m] == k + 1) & ~done[:m])
        if forced.size:
            slot, pf, has = decision.force(p_all[forced], active[forced])
            f = forced[has]
            _log(att, f, t_now[f], slot[has], pf[has], False, slot[has] == target[f])
            done[forced] = True
    return (np.asarray(att["request"], dtype=np.int64), np.asarray(att["t"], dtype=float),
            np.asarray(att["slot"], dtype=np.int64), np.asarray(att["belief"], dtype=float),
            np.asarray(att["voluntary"], dtype=bool), np.asarray(att["correct"], dtype=bool))


def _log(att, r, t, slot, belief, voluntary, correct):
    n = len(r)
    att["request"].extend(np.asarray(r).tolist())
    att["t"].extend(np.asarray(t).tolist())
    att["slot"].extend(np.asarray(slot).tolist())
    att["belief"].extend(np.asarray(belief).tolist())
    att["voluntary"].extend([voluntary] * n)
    att["correct"].extend(np.asarray(correct).tolist())


def _summarise(arr, batch: ReplayBatch, R: int, final_belief) -> ReplayResult:
    first_correct = np.zeros(R, bool)
    first_time = np.full(R, np.nan)
    first_vol = np.zeros(R, bool)
    multi_correct = np.zeros(R, bool)
    multi_time = np.full(R, np.nan)
    n_attempts = np.zeros(R, np.int64)
    order = np.argsort(arr["request"], kind="stable")
    req = arr["request"][order]
    if len(req):
        bounds = np.flatnonzero(np.r_[True, req[1:] != req[:-1], True])
        for a, b in zip(bounds[:-1], bounds[1:]):
            rows = order[a:b]
            r = req[a]
            n_attempts[r] = b - a
            first = rows[0]
            first_correct[r] = arr["correct"][first]
            first_vol[r] = arr["voluntary"][first]
            first_time[r] = max(0.0, arr["t"][first] - batch.onset[r])
            last = rows[-1]
            multi_correct[r] = arr["correct"][rows].any()
            multi_time[r] = max(0.0, arr["t"][last] - batch.onset[r])
    return ReplayResult(arr, first_correct, first_time, first_vol, multi_correct, multi_time, n_attempts, final_belief)
