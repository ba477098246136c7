"""The pure filter functions, the decision rule and the batched replay against
independent references: dense transition matrices and filterpy.discrete_bayes.update,
per row (tests/fusion/filter_reference.py)."""
from __future__ import annotations

import numpy as np
import pytest
from filterpy.discrete_bayes import update as fp_update

from fusion.config import FilterConfig
from fusion.filter import bayes, decision
from fusion.filter.replay import ReplayBatch, replay, replay_thresholds
from tests.fusion.filter_reference import reference_replay, transition_matrix


def _predict(b, dt, rate, active):
    na = active.sum(axis=-1)
    return bayes.predict(b, *bayes.chain(bayes.decay_rate(rate, na), na, dt), active)


def _update(b, lik, active=None):
    with np.errstate(divide="ignore"):
        ll = np.log(lik)
    return bayes.update(b, bayes.scaled(ll), ll, np.ones(b.shape, bool) if active is None else active)


def test_predict_matches_dense_transition_and_stays_normalised(rng):
    n = 7
    active = np.ones(n, bool)
    active[[2, 5]] = False
    b = rng.random(n) * active
    b /= b.sum()
    rate = bayes.switch_rate(0.9, n)
    for dt in (0.0, 0.017, 0.5, 3.0):
        got = _predict(b, dt, rate, active)
        np.testing.assert_allclose(got, transition_matrix(dt, rate, active) @ b, atol=1e-12)
        assert got[~active].max() == 0.0
        assert got.sum() == pytest.approx(1.0, abs=1e-12)


def test_transition_is_a_semigroup_so_row_spacing_does_not_matter(rng):
    # P(a) P(b) == P(a + b): sixty 1/60 s steps equal one 1 s step.
    active = np.ones(16, bool)
    rate = bayes.switch_rate(0.95, 16)
    b = rng.dirichlet(np.ones(16))
    many = b
    for _ in range(60):
        many = _predict(many, 1 / 60, rate, active)
    np.testing.assert_allclose(many, _predict(b, 1.0, rate, active), atol=1e-12)


def test_stay_probability_over_one_period_is_c():
    n = 16
    rate = bayes.switch_rate(0.8, n, period_s=1.0)
    P = np.stack([_predict(e, 1.0, rate, np.ones(n, bool)) for e in np.eye(n)], axis=1)  # column j: from j
    np.testing.assert_allclose(np.diag(P), 0.8)
    np.testing.assert_allclose(P.sum(axis=0), 1.0)
    off = P[~np.eye(n, dtype=bool)]
    np.testing.assert_allclose(off, 0.2 / (n - 1))


def test_stay_prob_at_or_below_uniform_is_refused():
    with pytest.raises(ValueError, match="must exceed 1/N"):
        bayes.switch_rate(0.05, 16)


def test_update_matches_filterpy_on_a_row_and_a_batch(rng):
    for _ in range(20):
        n = rng.integers(1, 20)
        prior = rng.dirichlet(np.ones(n), size=3)
        lik = rng.random((3, n)) * 3
        got = _update(prior, lik)
        for row, want in zip(got, (fp_update(lik[i], prior[i].copy()) for i in range(3))):
            np.testing.assert_allclose(row, want, atol=1e-12)
        np.testing.assert_array_equal(_update(prior[2], lik[2]), got[2])


def test_update_is_exact_where_the_scaled_product_vanishes():
    # All the likelihood where the belief is below the smallest normal double: the log-space step.
    prior = np.array([1e-310, 2e-310, 1.0 - 3e-310, 0.0])
    ll = np.array([0.0, 0.0, -800.0, 0.0])
    got = bayes.update(prior, bayes.scaled(ll), ll, np.array([True, True, True, False]))
    np.testing.assert_allclose(got, [1 / 3, 2 / 3, 0.0, 0.0], atol=1e-12)


def test_all_zero_likelihood_leaves_belief_unchanged_and_never_nan():
    prior = np.array([0.2, 0.3, 0.5])
    out = _update(prior, np.zeros(3))
    np.testing.assert_array_equal(out, prior)
    # Zero likelihood only where the belief is already zero: also no information.
    out2 = _update(np.array([0.0, 0.4, 0.6]), np.array([1.0, 0.0, 0.0]))
    assert not np.isnan(out2).any()
    np.testing.assert_allclose(out2, [0.0, 0.4, 0.6])


def test_excluded_object_stays_zero_through_predict_and_update(rng):
    b, active = decision.exclude(rng.dirichlet(np.ones(5)), np.ones(5, bool), 3)
    rate = bayes.switch_rate(0.9, 5)
    for _ in range(10):
        b = _update(_predict(b, 0.7, rate, active), np.exp(rng.normal(size=5) * 5), active)
        assert b[3] == 0.0
        assert b.sum() == pytest.approx(1.0)


def test_one_object_and_all_but_one_excluded():
    one = np.array([True])
    assert _predict(bayes.uniform(one), 2.0, bayes.switch_rate(0.9, 1), one)[0] == 1.0
    b, active = np.full(4, 0.25), np.ones(4, bool)
    for i in (0, 1, 2):
        b, active = decision.exclude(b, active, i)
    np.testing.assert_allclose(_predict(b, 5.0, bayes.switch_rate(0.9, 4), active), [0, 0, 0, 1])


def test_decision_rule_on_a_row_and_a_batch():
    p = np.array([[0.1, 0.7, 0.2], [0.5, 0.1, 0.4], [0.0, 0.0, 1.0]])
    slot, belief, vol = decision.commit(p, 0.6, np.array([True, True, False]))
    assert slot.tolist() == [1, 0, 2] and belief.tolist() == [0.7, 0.5, 1.0] and vol.tolist() == [True, False, False]
    assert decision.commit(p[0], 0.7) == (1, 0.7, True) and not decision.commit(p[0], 0.71)[2]
    active = np.array([[True, False, True], [False, True, True], [False, False, False]])
    slot, belief, possible = decision.force(p, active)
    assert slot[:2].tolist() == [2, 2] and belief[:2].tolist() == [0.2, 0.4] and possible.tolist() == [1, 1, 0]
    b, act = decision.exclude(p[1], np.ones(3, bool), 0)
    np.testing.assert_allclose(b, [0.0, 0.2, 0.8])
    assert act.tolist() == [False, True, True]
    b, act = decision.exclude(p[2], np.array([False, False, True]), 2)  # the last candidate: no belief left
    assert not act.any() and (b == 0).all()


def _random_batch(rng, R=6, N=5, max_len=30, zero_rows=True):
    lengths = rng.integers(1, max_len, size=R)
    offsets = np.r_[0, np.cumsum(lengths)]
    n = offsets[-1]
    t = np.concatenate([np.cumsum(rng.exponential(0.6, size=m)) - 0.5 for m in lengths])
    dt = np.zeros(n)
    for r in range(R):
        a, b = offsets[r], offsets[r + 1]
        dt[a + 1 : b] = np.diff(t[a:b])
    cont = rng.normal(scale=0.6, size=(n, N))
    disc = np.where(rng.random((n, N)) < 0.2, rng.normal(scale=1.5, size=(n, N)), 0.0)
    if zero_rows:
        disc[rng.random(n) < 0.05] = -np.inf  # all likelihoods zero
    Ns = rng.integers(1, N + 1, size=R)
    active = np.arange(N)[None, :] < Ns[:, None]
    target = np.array([rng.integers(0, k) for k in Ns])
    cfg = FilterConfig(stay_prob=0.9)
    rate = np.array([bayes.switch_rate(cfg.stay_prob, k) for k in Ns])
    return ReplayBatch(
        np.array([f"p{r}" for r in range(R)], dtype=object), np.arange(R), offsets, t, dt, cont, disc, active,
        target, rng.uniform(0, 1, R), rate, np.full((R, N), "o", dtype=object),
    )


def test_batched_replay_agrees_with_filterpy_reference(rng):
    for trial in range(5):
        batch = _random_batch(rng)
        for threshold in (0.85, 0.6):
            res, beliefs = replay(batch, threshold=threshold, record_beliefs=True)
            ref_b, ref_att = reference_replay(batch, threshold)
            order = np.argsort(res.attempts["request"], kind="stable")  # replay logs in time order
            got_att = [(int(res.attempts["request"][j]), int(res.attempts["slot"][j]),
                        bool(res.attempts["voluntary"][j]), bool(res.attempts["correct"][j])) for j in order]
            want_att = [(r, i, bool(v), bool(c)) for (r, k, i, v, c) in ref_att]
            assert got_att == want_att
            # Beliefs agree on every row the reference visited (before its decisions).
            for (r, k, i, v, c) in ref_att:
                a = batch.offsets[r]
                np.testing.assert_allclose(beliefs[a : k + 1], ref_b[a : k + 1], atol=1e-9)


def test_replay_never_produces_nan(rng):
    batch = _random_batch(rng, zero_rows=True)
    batch.cont[:] = -np.inf
    res, beliefs = replay(batch, record_beliefs=True)
    assert not np.isnan(beliefs).any()
    assert (res.n_attempts >= 1).all()


def _same_result(a, b) -> bool:
    fields = ("first_correct", "first_time", "first_voluntary", "multi_correct", "multi_time", "n_attempts",
              "final_belief")
    return (all(np.array_equal(a.attempts[k], b.attempts[k]) for k in a.attempts)
            and all(np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True) for f in fields))


def test_all_thresholds_in_one_replay_equal_one_replay_each_bit_for_bit(rng):
    thresholds = [0.3, 0.5, 0.85, 0.99, 0.5]
    for trial in range(4):
        batch = _random_batch(rng, R=7, N=6, max_len=40)
        busy = None if trial % 2 else (lambda r, slot: 0.4 + 0.1 * r + 0.05 * slot)  # the robot's cost
        together = replay_thresholds(batch, thresholds, busy_time=busy)
        assert len(together) == len(thresholds)
        for th, res in zip(thresholds, together):
            assert _same_result(res, replay(batch, th, busy_time=busy)), (trial, th)


def test_compiled_replay_equals_the_numpy_loop_bit_for_bit(rng, monkeypatch):
    pytest.importorskip("numba")
    from fusion.filter import replay_kernel

    thresholds = [0.2, 0.5, 0.85, 0.97]
    for trial in range(6):
        batch = _random_batch(rng, R=9, N=(5, 16)[trial % 2], max_len=50, zero_rows=True)  # vanishing rows: the log step
        compiled = replay_thresholds(batch, thresholds)
        got, beliefs = replay(batch, 0.6, record_beliefs=True)
        with monkeypatch.context() as m:
            m.setattr(replay_kernel, "available", lambda: False)  # the numpy loop
            want = replay_thresholds(batch, thresholds)
            want_one, want_beliefs = replay(batch, 0.6, record_beliefs=True)
        assert all(_same_result(a, b) for a, b in zip(compiled, want)), trial
        assert _same_result(got, want_one) and np.array_equal(beliefs, want_beliefs), trial
