"""The commit policies of the live loop: the cost-aware commit's rule and what it
learns from recordings (demo/loop/cost_policy.py), checked against direct loops."""
from __future__ import annotations

import numpy as np
import pytest

from demo.loop.commit_policy import ThresholdPolicy
from demo.loop.cost_policy import SILENT_S, THETAS, CostModel, CostPolicy, Segments, learn_cost_model, segments_of


def _model(wait=((4.0, 8.0), (2.0, 6.0)), answer=3.0, clarify=5.0) -> CostModel:
    grid = np.linspace(0, 1, 11)
    return CostModel(tuple(grid), tuple(grid), wait, ((0.5, 0.1), (0.7, 0.2)), answer, clarify, 7.0, 100, 10)


def test_cost_rule_weighs_the_expected_loss_against_waiting():
    pol = CostPolicy(_model())  # q(p) = p; loss = max(busy, 3) + 5
    # first round, talking: commit when (1 - p) * 8 <= 4, i.e. p >= 0.5
    assert pol.commit(0, 0.5, 0.0, 1.0) and not pol.commit(0, 0.49, 0.0, 1.0)
    # silent: W = 8, p >= 0
    assert pol.commit(0, 0.01, SILENT_S, 1.0) and not pol.commit(0, 0.01, SILENT_S - 0.01, 1.0)
    # after a rejection (clarification), talking: (1 - p) * 8 <= 2 -> p >= 0.75
    assert pol.commit(0, 0.75, 0.0, 1.0, rejected=1) and not pol.commit(0, 0.74, 0.0, 1.0, rejected=1)
    # a candidate whose motion outlasts the answer raises its own bar: loss = 11 -> p >= 1 - 4/11
    assert not pol.commit(0, 0.6, 0.0, 6.0) and pol.commit(0, 0.64, 0.0, 6.0)
    assert ThresholdPolicy(0.7).commit(0, 0.7, 0.0, np.nan) and not ThresholdPolicy(0.7).commit(0, 0.69, 0.0, 0.0)


def _random_segments(rng, n_seg=40) -> Segments:
    p, right, silent, t, seg, start, end, end_right = [], [], [], [], [], [], [], []
    for k in range(n_seg):
        n = int(rng.integers(1, 12))
        t0 = float(rng.uniform(0, 5))
        times = t0 + np.cumsum(rng.uniform(0.05, 1.0, n))
        p += list(rng.uniform(0, 1, n))
        right += list(rng.random(n) < 0.5)
        silent += list(rng.random(n) < 0.4)
        t += list(times)
        seg += [k] * n
        start.append(t0)
        end.append(times[-1] + rng.uniform(0, 3))
        end_right.append(bool(rng.random() < 0.5))
    return Segments(np.array(p), np.array(right), np.array(silent), np.array(t), np.array(seg), np.array(start),
                    np.array(end), np.array(end_right))


def test_segment_cost_is_the_rule_replayed_row_by_row(rng):
    s = _random_segments(rng)
    q = s.p  # a calibration q(p) = p
    for th_talk, th_silent in ((0.3, 0.8), (0.9, 0.1), (1.01, 1.01), (0.0, 0.0)):
        times, wrong = [], []
        for k in range(len(s.start)):
            rows = np.flatnonzero(s.seg == k)
            for i in rows:
                if q[i] >= (th_silent if s.silent[i] else th_talk):
                    times.append(s.t[i] - s.start[k])
                    wrong.append(not s.right[i])
                    break
            else:  # never: the forced guess at the segment's end
                times.append(s.end[k] - s.start[k])
                wrong.append(not s.end_right[k])
        A, B = s.cost(th_talk, th_silent, q)
        assert A == pytest.approx(np.mean(times)) and B == pytest.approx(np.mean(wrong))


def _trace(rng, n=30, n_obj=4, target=1, guesses=(), towards=None):
    """A recorded request: beliefs drifting towards the target (or the block ``towards``:
    a request the filter gets wrong), the person silent in stretches."""
    t = np.cumsum(rng.uniform(0.1, 0.6, n))
    bel = rng.dirichlet(np.ones(n_obj), n)
    bel[:, target if towards is None else towards] += np.linspace(0, 2, n)
    bel /= bel.sum(axis=1, keepdims=True)
    return {"t": t, "beliefs": bel, "target": target, "silent": rng.uniform(0, 3, n), "onset": float(t[2]),
            "guesses": [list(g) for g in guesses]}


def test_learned_clarification_cost_is_its_fixed_point(rng):
    traces = [_trace(rng, guesses=((15, 0, 17), (24, 1, None))) for _ in range(30)]
    traces += [_trace(rng, guesses=((12, 2, 13), (20, 3, 22), (27, 1, None))) for _ in range(30)]
    # misled requests: every rule guesses some of them wrong, so a wrong guess's cost matters
    traces += [_trace(rng, guesses=((15, 0, 17), (24, 1, None)), towards=3) for _ in range(15)]
    m = learn_cost_model(traces)
    assert m.answer_s == pytest.approx(np.median([t["t"][17] - t["t"][15] for t in traces[:30] + traces[60:]]
                                                 + [x for t in traces[30:60] for x in (t["t"][13] - t["t"][12],
                                                                                       t["t"][22] - t["t"][20])]))
    first, clar, _ = segments_of(traces)  # the segments the model was learned on
    q = lambda p: np.interp(p, m.q_x, m.q_y)
    A, B = clar.cost(*m.theta[1], q(clar.p))
    assert B > 0.05  # the misled requests: the fixed point is not trivial
    assert m.clarify_s == pytest.approx(A + B * (m.answer_s + m.clarify_s))  # C = A + B (L + C)
    # no other rule of the grid makes clarifications shorter
    for a in THETAS[::7]:
        for b in THETAS[::7]:
            A2, B2 = clar.cost(a, b, q(clar.p))
            assert (A2 + B2 * m.answer_s) / (1 - B2) >= m.clarify_s - 1e-9 if B2 < 1 else True
    A, B = first.cost(*m.theta[0], q(first.p))
    assert m.first_s == pytest.approx(A + B * (m.answer_s + m.clarify_s))
    loss = m.answer_s + m.clarify_s
    assert m.wait_s[0][0] == pytest.approx((1 - m.theta[0][0]) * loss)

