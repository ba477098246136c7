"""Temporal-prior features and evidence against closed-form cases."""
from __future__ import annotations

from collections import Counter

import numpy as np
from scipy.stats import multivariate_normal

from fusion.config import FilterConfig
from fusion.filter.prepare import ParticipantRequests
from fusion.temporal.features import TimingFeatures, timing_features
from fusion.temporal.gmm import TemporalGMM
from fusion.temporal.tp_model import TPModel


def _participant(t, head_xy, fix, speaking, deictic_new=None, left_xy=None, left_on=None):
    """One request, two objects at (0, 0) and (0.3, 0)."""
    n = len(t)
    t = np.asarray(t, float)
    nan2 = np.full((n, 2), np.nan)
    left_xy = nan2 if left_xy is None else np.asarray(left_xy, float)
    left_on = np.zeros(n, bool) if left_on is None else np.asarray(left_on, bool)
    return ParticipantRequests(
        participant_id="p", object_ids=np.array(["a", "b"], dtype=object),
        objects_xy=np.array([[0.0, 0.0], [0.3, 0.0]]),
        attributes={k: np.array(["x", "x"], dtype=object) for k in ("colour", "shape", "size")},
        request_ids=np.array([0]), offsets=np.array([0, n]), t=t, dt=np.r_[0.0, np.diff(t)],
        points={"head": np.asarray(head_xy, float), "left": np.where(left_on[:, None], left_xy, np.nan),
                "right": nan2},
        fixation=np.asarray(fix, bool), pointing={"left": left_on, "right": np.zeros(n, bool)},
        target=np.array([0]), onset=np.array([t[np.flatnonzero(speaking)[0]]]), speaking=np.asarray(speaking, bool),
        tokens=np.zeros(0, object), change_row=np.zeros(0, np.int64), change_token=np.zeros(0, np.int64),
        change_count=np.zeros(0, np.int64),
        deictic_new=np.zeros(n, np.int64) if deictic_new is None else np.asarray(deictic_new),
        final_tokens=[Counter()], texts=np.array([""], dtype=object), text_code=np.zeros(n, np.int32),
        calibration_fallback={},
    )


def test_lags_pair_each_object_with_its_nearest_onset():
    t = [0.0, 0.5, 1.0, 1.5, 2.0, 2.6, 3.0, 4.0]
    a, b = [0.01, 0.0], [0.29, 0.01]
    head = [b, b, a, a, b, b, a, a]
    fix = [1, 1, 1, 1, 1, 1, 0, 0]  # b from 0.0, a from 1.0 (a jump, no gap row), b again from 2.0
    speaking = [0, 0, 0, 1, 1, 1, 1, 1]  # onset at 1.5
    left_on = [0, 0, 0, 0, 0, 1, 1, 0]
    left = [[0.3, 0.0]] * 8
    part = _participant(t, head, fix, speaking, left_xy=left, left_on=left_on)
    f = timing_features(part, window_s=3.0, after_s=1.0)
    # one onset event at 1.5, scored at the first row with t >= 2.5 (row 5, t = 2.6)
    assert f.etype.tolist() == [0] and f.row.tolist() == [5]
    X = f.X[0]
    np.testing.assert_allclose(X[0], [0.5, np.nan, np.nan])  # a: fixation from 1.0 -> 1.5 - 1.0
    # b: fixations from 0.0 and 2.0; the nearer onset to 1.5 is 2.0 -> -0.5; its pointing starts at 2.6 > 2.5: outside
    np.testing.assert_allclose(X[1], [-0.5, np.nan, np.nan])


def test_event_whose_window_never_closes_is_not_scored():
    t = [0.0, 1.0, 1.2]
    part = _participant(t, [[0, 0]] * 3, [1, 1, 1], [0, 1, 1])
    assert len(timing_features(part, after_s=1.0).request) == 0


def _tp_with(g, q):
    tp = TPModel(FilterConfig())
    tp.config = FilterConfig()
    tp.gmms_ = {"onset": g}
    tp.background_ = {"onset": q}
    tp.dims_ = {"onset": np.array([0, 1, 2])}
    tp.delays_ = np.zeros(3)  # pair at the nearest onset (hand-built features carry no candidates)
    return tp


def test_evidence_is_the_marginal_likelihood_ratio():
    g = TemporalGMM.from_params([1.0], [[0.4, 0.3, 0.2]], [np.diag([0.05, 0.2, 0.2]) + 0.01])
    q = TemporalGMM.from_params([0.5, 0.5], [[0.0, 0.0, 0.0], [2.0, 1.0, 1.0]],
                                [np.eye(3) * 1.5, np.eye(3) * 0.8])
    tp = _tp_with(g, q)
    X = np.array([[[0.5, np.nan, np.nan], [np.nan, np.nan, np.nan], [1.2, 0.1, np.nan]]])
    feat = TimingFeatures(np.array([0]), np.array([0]), np.array([2]), np.array([1.0]), X)
    part = _participant([0.0, 1.0, 2.0], [[0, 0]] * 3, [0, 0, 0], [0, 1, 1])
    part.objects_xy = np.zeros((3, 2))
    part.object_ids = np.array(["a", "b", "c"], dtype=object)
    disc = tp.tp_evidence(part, feat)

    def ref(x, mixture):
        o = np.isfinite(x)
        return np.log(sum(w * multivariate_normal(m[o], c[np.ix_(o, o)]).pdf(x[o])
                          for w, m, c in zip(mixture.weights_, mixture.means_, mixture.covariances_)))

    want = [ref(X[0, 0], g) - ref(X[0, 0], q), 0.0, ref(X[0, 2], g) - ref(X[0, 2], q)]
    np.testing.assert_allclose(disc[2], want, rtol=1e-10)
    assert not disc[[0, 1]].any()


def test_online_adaptation_starts_from_the_population_prior_and_then_moves():
    rng = np.random.default_rng(0)
    g = TemporalGMM.from_params([1.0], [[0.4, 0.3, 0.2]], [np.eye(3) * 0.1])
    q = TemporalGMM.from_params([1.0], [[0.0, 0.0, 0.0]], [np.eye(3) * 2.0])
    tp = _tp_with(g, q)
    tp.config = FilterConfig(relevance=4.0)
    # three requests with onset events whose target lags sit at 1.0 instead of 0.4
    n = 12
    t = np.arange(n, dtype=float)
    part = _participant(t, [[0, 0]] * n, [0] * n, [1] * n)
    part.offsets = np.array([0, 4, 8, 12])
    part.target = np.array([0, 0, 0])
    part.request_ids = np.arange(3)
    part.onset = np.array([0.0, 4.0, 8.0])
    X = np.full((3, 2, 3), np.nan)
    X[:, 0, 0] = 1.0 + rng.normal(scale=0.01, size=3)
    X[:, 1, 0] = 1.0
    feat = TimingFeatures(np.arange(3), np.zeros(3, np.int64), np.array([2, 6, 10]), np.array([0.0, 4.0, 8.0]), X)
    plain = tp.tp_evidence(part, feat, adapt=False)
    history = []
    adapted = tp.tp_evidence(part, feat, adapt=True, history=history)
    np.testing.assert_allclose(adapted[2], plain[2])  # the first request uses the population prior
    assert history[0]["onset"] is g
    # afterwards the prior's head mean moves towards 1.0 and lags there score higher
    assert history[1]["onset"].means_[0, 0] > 0.4
    assert history[2]["onset"].means_[0, 0] > history[1]["onset"].means_[0, 0]
    assert adapted[6, 0] > plain[6, 0] and adapted[10, 0] > adapted[6, 0]
