"""The same piecewise-constant request, event-sampled at its change points and
sampled at 60 Hz, gives consistent beliefs: evidence is weighted by the time each
row covers and the transition is defined per unit of time."""
from __future__ import annotations

import numpy as np

from fusion.filter import bayes
from fusion.filter.replay import ReplayBatch, replay


def _batch(t, held_ll, N, stay=0.95):
    n = len(t)
    dt = np.r_[0.0, np.diff(t)]
    cont = np.zeros((n, N))
    cont[1:] = held_ll[:-1] * dt[1:, None]
    return ReplayBatch(np.array(["p"], dtype=object), np.array([0]), np.array([0, n]), t, dt, cont,
                       np.zeros((n, N)), np.ones((1, N), bool), np.array([0]), np.array([0.0]),
                       np.array([bayes.switch_rate(stay, N)]), np.full((1, N), "o", dtype=object))


def test_event_and_60hz_rows_give_consistent_beliefs(rng):
    N = 16
    change = np.r_[0.0, np.cumsum(rng.integers(20, 90, size=25)) / 60.0]  # change points on the 60 Hz grid
    level = rng.normal(scale=0.8, size=(len(change), N))  # log-likelihood per second in each interval
    # event sampling: one row at each change point
    ev_res, ev_b = replay(_batch(change, level, N), threshold=2.0, record_beliefs=True)
    # 60 Hz: rows every 1/60 s, each holding the level of its interval
    t60 = np.arange(int(round(change[-1] * 60)) + 1) / 60.0
    which = np.searchsorted(change, t60 + 1e-9, side="right") - 1
    hz_res, hz_b = replay(_batch(t60, level[which], N), threshold=2.0, record_beliefs=True)
    at = np.searchsorted(t60, change - 1e-9)
    diff = np.abs(ev_b - hz_b[at]).max()
    assert diff < 0.05, diff
    # Strang splitting is second order: with every interval cut in two (rows at the
    # midpoints too, holding the same values) the gap to 60 Hz shrinks about fourfold.
    mid = np.sort(np.r_[change, (change[:-1] + change[1:]) / 2])
    lev2 = level[np.searchsorted(change, mid + 1e-9, side="right") - 1]
    ev2 = replay(_batch(mid, lev2, N), threshold=2.0, record_beliefs=True)[1]
    keep = np.searchsorted(mid, change - 1e-9)
    diff2 = np.abs(ev2[keep] - hz_b[at]).max()
    assert diff2 < diff / 2.5, (diff, diff2)
    # and the difference is a discretisation effect: without transitions it vanishes
    ev0 = replay(_batch(change, level, N, stay=1.0), threshold=2.0, record_beliefs=True)[1]
    hz0 = replay(_batch(t60, level[which], N, stay=1.0), threshold=2.0, record_beliefs=True)[1]
    np.testing.assert_allclose(ev0, hz0[at], atol=1e-9)


def test_doubling_the_row_rate_does_not_double_the_evidence(rng):
    N = 4
    t = np.arange(11) * 0.5
    ll = np.tile(np.array([0.0, -1.0, -2.0, -3.0]), (11, 1))
    b1 = replay(_batch(t, ll, N, stay=1.0), threshold=2.0, record_beliefs=True)[1][-1]
    t2 = np.arange(21) * 0.25
    b2 = replay(_batch(t2, np.tile(ll[0], (21, 1)), N, stay=1.0), threshold=2.0, record_beliefs=True)[1][-1]
    np.testing.assert_allclose(b1, b2, atol=1e-12)
    # closed form: 5 s of log-likelihood per second l_i -> softmax(5 l)
    want = np.exp(5 * ll[0]) / np.exp(5 * ll[0]).sum()
    np.testing.assert_allclose(b1, want, atol=1e-12)
