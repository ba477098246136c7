"""The live BeliefFilter, fed one row at a time, agrees with the batched replay
(and the live temporal tracker with the batch lag vectors) on simulated requests."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from demo.participants.simulate import simulate
from demo.participants.simulation_config import SimulationConfig
from fusion.config import Adaptation, FilterConfig
from fusion.data.schema import DATAPOINT_COLUMNS, MISSING_BOOL, row_flag, row_value
from fusion.evaluation.folds import prepare
from fusion.filter.belief_filter import BeliefFilter
from fusion.filter.bf_model import BFModel
from fusion.filter.calibration import Calibration, CalibrationConfig
from tests.fusion.filter_reference import reference_replay
from fusion.filter.replay import replay
from fusion.temporal.features import EVENT_TYPES
from fusion.temporal.live_scorer import LiveTemporalScorer
from fusion.temporal.tp_model import TemporalPriorWarning, TPModel


def _fit_tp(train, feats):
    # Five small participants leave some event types with too few samples for a
    # prior; that is reported by a warning and those types are not scored, which
    # both the live and the batched paths must then agree on.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TemporalPriorWarning)
        tp = TPModel(FilterConfig()).fit(train, feats)
    assert tp.gmms_, "at least one event type must be scored for this test to mean anything"
    return tp


@pytest.fixture(scope="module")
def small():
    ds, truth = simulate(SimulationConfig(participants=5, requests=8), seed=3)
    prep = prepare(ds, FilterConfig())
    return ds, prep


def _rows(ds, pid, r):
    k = [i for i in ds.requests.of_participant(pid)][r]
    tab = ds.request_rows(k)
    return [tab.row(i) for i in range(len(tab))]


def _calibration(ds, pid):
    return Calibration(CalibrationConfig()).fit(ds.calibration_of(pid), pid)


@pytest.mark.parametrize("with_tp", [False, True])
def test_live_filter_matches_batched_replay(small, with_tp):
    ds, prep = small
    held = 0
    train = [p for i, p in enumerate(prep.parts) if i != held]
    part = prep.parts[held]
    if with_tp:
        tp = _fit_tp(train, [f for i, f in enumerate(prep.feats) if i != held])
        model = tp.bf_
        batch = model.batch([part]).with_disc(tp.tp_evidence(part, prep.feats[held]))
    else:
        model = BFModel(FilterConfig()).fit(train)
        batch = model.batch([part])
    _, beliefs = replay(batch, threshold=2.0, record_beliefs=True)
    pid = part.participant_id
    objs = [ds.objects_of(pid).row(i) for i in range(part.n_objects)]
    live = BeliefFilter(objs, model, _calibration(ds, pid),
                        temporal=LiveTemporalScorer(tp, objs) if with_tp else None)
    for r in range(len(part.target)):
        live.reset()
        a = part.offsets[r]
        for j, row in enumerate(_rows(ds, pid, r)):
            b = live.step(row)
            np.testing.assert_allclose(b, beliefs[a + j], atol=1e-9)


def test_batched_replay_matches_filterpy_reference_on_simulated_requests(small):
    ds, prep = small
    tp = _fit_tp(prep.parts[1:], prep.feats[1:])
    part = prep.parts[0]
    batch = tp.bf_.batch([part]).with_disc(tp.tp_evidence(part, prep.feats[0]))
    res, beliefs = replay(batch, threshold=0.85, record_beliefs=True)
    ref_b, ref_att = reference_replay(batch, 0.85)
    got = sorted(zip(res.attempts["request"].tolist(), res.attempts["t"].tolist(), res.attempts["slot"].tolist()))
    want = sorted((r, float(batch.t[k]), i) for (r, k, i, v, c) in ref_att)
    assert got == want and len(got) >= len(part.target)
    for (r, k, i, v, c) in ref_att:
        a = batch.offsets[r]
        np.testing.assert_allclose(beliefs[a : k + 1], ref_b[a : k + 1], atol=1e-9)


def test_live_tracker_matches_batch_lag_vectors(small):
    ds, prep = small
    held = 1
    tp = _fit_tp([p for i, p in enumerate(prep.parts) if i != held],
                 [f for i, f in enumerate(prep.feats) if i != held])
    part, feat = prep.parts[held], prep.feats[held]
    pid = part.participant_id
    objs = [ds.objects_of(pid).row(i) for i in range(part.n_objects)]
    scorer = LiveTemporalScorer(tp, objs)
    calib = _calibration(ds, pid)
    bf = BeliefFilter(objs, tp.bf_, calib)
    n_events = 0
    for r in range(len(part.target)):
        scorer.reset()
        sel = feat.of_request(r)
        want = [(EVENT_TYPES[e], X) for e, X in zip(feat.etype[sel], feat.paired(tp.delays_, sel))]
        for row in _rows(ds, pid, r):
            scorer.observe(float(row["t"]), row, bf._points(row))
        got = scorer._events
        assert len(got) == len(want)
        # same multiset of (type, lag matrix)
        key = lambda e: (e[0], tuple(np.nan_to_num(e[1], nan=99).round(9).ravel()))  # noqa: E731
        assert sorted(map(key, got)) == sorted(map(key, want))
        n_events += len(want)
    assert n_events > 5


def _as_text(row: dict) -> dict:
    """A datapoints row as a sensor stream or csv.DictReader gives it: every field text,
    '' where the value is missing (as the writer writes the file)."""
    kinds = {c: k for c, k, _ in DATAPOINT_COLUMNS}
    out = {}
    for c, v in row.items():
        kind = kinds.get(c, "str")
        if kind == "float":
            out[c] = "" if math.isnan(v) else repr(v)
        elif kind == "bool":
            out[c] = {0: "0", 1: "1", MISSING_BOOL: ""}[v]
        else:
            out[c] = str(v)
    return out


def test_live_filter_reads_text_rows_as_the_reader_does(small):
    ds, prep = small
    held = 2
    tp = _fit_tp([p for i, p in enumerate(prep.parts) if i != held],
                 [f for i, f in enumerate(prep.feats) if i != held])
    pid = prep.parts[held].participant_id
    objs = [ds.objects_of(pid).row(i) for i in range(prep.parts[held].n_objects)]
    calib = _calibration(ds, pid)
    cfg = FilterConfig(head_fixations_only=True)  # the head_fixation flag matters too
    typed = BeliefFilter(objs, tp.bf_, calib, cfg, temporal=LiveTemporalScorer(tp, objs))
    text = BeliefFilter(objs, tp.bf_, calib, cfg, temporal=LiveTemporalScorer(tp, objs))
    rows = [row for r in range(3) for row in _rows(ds, pid, r)]
    assert {row["left_pointing"] for row in rows} | {row["right_pointing"] for row in rows} >= {0, 1}
    assert {row["head_fixation"] for row in rows} >= {0, 1} and {row["speaking"] for row in rows} >= {0, 1}
    for r in range(3):
        typed.reset()
        text.reset()
        for row in _rows(ds, pid, r):
            np.testing.assert_array_equal(text.step(_as_text(row)), typed.step(row))


@pytest.mark.parametrize("value, flag", [(1, True), ("1", True), (1.0, True), ("1.0", True), (True, True),
                                         (0, False), ("0", False), ("", False), (None, False),
                                         (MISSING_BOOL, False)])
def test_row_flag_is_set_only_by_one(value, flag):
    assert row_flag(value) is flag


def test_row_fields_that_are_not_numbers_are_errors():
    assert math.isnan(row_value("")) and math.isnan(row_value(None)) and row_value("0.25") == 0.25
    for bad in ("yes", "x1", object()):
        with pytest.raises(ValueError, match="expected a number or an empty field"):
            row_flag(bad)


@pytest.mark.parametrize("model_fixations_only, filter_fixations_only", [(False, True), (True, False)])
def test_the_filters_own_config_decides_which_head_rows_count(small, model_fixations_only, filter_fixations_only):
    # A BeliefFilter may be given a config other than its model's: every step must then
    # follow the filter's.  The rows keep only the head (never fixating): with
    # head_fixations_only nothing is observed and the belief stays uniform.
    ds, prep = small
    pid = prep.parts[0].participant_id
    model = BFModel(FilterConfig(head_fixations_only=model_fixations_only)).fit(prep.parts[1:])
    objs = [ds.objects_of(pid).row(i) for i in range(prep.parts[0].n_objects)]
    live = BeliefFilter(objs, model, _calibration(ds, pid), FilterConfig(head_fixations_only=filter_fixations_only))
    live.reset()
    for row in _rows(ds, pid, 0):
        b = live.step(dict(row, head_fixation=0, left_pointing=0, right_pointing=0, speech_text=""))
    uniform = np.full(len(objs), 1.0 / len(objs))
    if filter_fixations_only:
        np.testing.assert_allclose(b, uniform, rtol=1e-12)
    else:
        assert np.abs(b - uniform).max() > 0.01


@pytest.mark.parametrize("adaptation", [None, Adaptation(2.0, ("means", "covariances"), True)],
                         ids=["paper", "oa-star"])
def test_live_online_adaptation_matches_the_batched_one(small, adaptation):
    """BF+TP+OA (the paper's) and an adaptation of the kind BF+TP+OA* chooses (the
    covariances and the background adapted too), live request after request with
    resolve(), against tp_evidence(adapt=True)."""
    ds, prep = small
    held = 1
    tp = _fit_tp([p for i, p in enumerate(prep.parts) if i != held], [f for i, f in enumerate(prep.feats) if i != held])
    part = prep.parts[held]
    ev = tp.tp_evidence(part, prep.feats[held], adapt=True, adaptation=adaptation)
    assert np.abs(ev - tp.tp_evidence(part, prep.feats[held])).max() > 1e-6  # adaptation changed something
    _, beliefs = replay(tp.bf_.batch([part]).with_disc(ev), threshold=2.0, record_beliefs=True)
    pid = part.participant_id
    objs = [ds.objects_of(pid).row(i) for i in range(part.n_objects)]
    scorer = LiveTemporalScorer(tp, objs, adapt=True, adaptation=adaptation)
    live = BeliefFilter(objs, tp.bf_, _calibration(ds, pid), temporal=scorer)
    for r in range(len(part.target)):
        live.reset()
        a = part.offsets[r]
        for j, row in enumerate(_rows(ds, pid, r)):
            np.testing.assert_allclose(live.step(row), beliefs[a + j], atol=1e-9)
        scorer.resolve(part.object_ids[part.target[r]])
