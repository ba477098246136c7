"""BeliefFilter.step on generated rows: real rows of a simulated request with fields
replaced by NaN, inf, 1e308, empty, junk text, flags other than 0/1, revised or
non-text speech, missing columns, and times that repeat or go backwards; objects
excluded on the way.  After every step the belief is finite, non-negative and sums
to 1 over the candidates (0 on the excluded), or the row is one the filter must
refuse by the reader's rules and it raised a ValueError naming a bad column and
left its belief as it was.  Examples per run: the hypothesis profile's (tests/conftest.py)."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import event, example, given
from hypothesis import strategies as st
from sklearn.exceptions import ConvergenceWarning

from demo.participants.simulate import simulate
from demo.participants.simulation_config import SimulationConfig
from fusion.config import FilterConfig
from fusion.data.schema import SENSOR_COLUMNS
from fusion.evaluation.folds import prepare
from fusion.filter.belief_filter import BeliefFilter
from fusion.filter.bf_model import BFModel
from fusion.filter.calibration import Calibration, CalibrationConfig
from fusion.temporal.live_scorer import LiveTemporalScorer
from fusion.temporal.tp_model import TemporalPriorWarning, TPModel

NUMBERS = [c for c, k in SENSOR_COLUMNS if k == "float"]
FLAGS = [c for c, k in SENSOR_COLUMNS if k == "bool"] + ["speaking"]
WORDS = ["the", "red", "blue", "green", "yellow", "brick", "cube", "cylinder", "small", "large", "this", "that",
         "one", "left", "right", "uh", "give", "me", "there"]


@pytest.fixture(scope="module")
def setting():
    ds, _ = simulate(SimulationConfig(participants=4, requests=4), seed=5)
    prep = prepare(ds, FilterConfig())
    pid = ds.participants[0]
    train = [p for p in prep.parts if p.participant_id != pid]
    feats = [f for p, f in zip(prep.parts, prep.feats) if p.participant_id != pid]
    with warnings.catch_warnings():  # four small participants: some event types get no prior (reported)
        warnings.simplefilter("ignore", TemporalPriorWarning)
        warnings.simplefilter("ignore", ConvergenceWarning)
        tp = TPModel(FilterConfig()).fit(train, feats)
    objs = [ds.objects_of(pid).row(i) for i in range(len(ds.objects_of(pid)))]
    calibration = Calibration(CalibrationConfig()).fit(ds.calibration_of(pid), pid)
    with warnings.catch_warnings():  # no calibration data: each modality falls back to geometry (a warning each)
        warnings.simplefilter("ignore", UserWarning)
        geometry = Calibration(CalibrationConfig()).fit(None, pid)
    bf = BFModel(FilterConfig()).fit(train)
    filters = {"bf": BeliefFilter(objs, bf, calibration),
               "bf, geometry": BeliefFilter(objs, bf, geometry),  # huge sensor values map to huge points
               "bf+tp+oa": BeliefFilter(objs, tp.bf_, calibration, temporal=LiveTemporalScorer(tp, objs, adapt=True))}
    tab = ds.request_rows(int(ds.requests.of_participant(pid)[0]))
    return filters, [tab.row(i) for i in range(len(tab))]


ODD = st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0, "", None, "0.5", " 2", "nan",
                       "inf", "junk", 0, 1, -1, 2, True, 0.5])
VALUE = st.one_of(ODD, st.floats(), st.floats(-3, 3))
SPEECH = st.one_of(st.lists(st.sampled_from(WORDS), max_size=6).map(" ".join), st.sampled_from([None, "", 5, b"red"]),
                   st.text(max_size=8))


@st.composite
def requests(draw, base_rows):
    """A request's rows: real rows with some fields replaced, times moved, keys dropped."""
    rows, t = [], 0.0
    for k in range(draw(st.integers(1, 8))):
        row = dict(base_rows[k % len(base_rows)])
        how = draw(st.sampled_from(["forward", "forward", "forward", "same", "back", "odd"]))
        if how == "forward":
            t += draw(st.floats(0.0, 5.0))
            row["t"] = t
        elif how == "same":
            row["t"] = t
        elif how == "back":
            row["t"] = t - draw(st.floats(1e-9, 5.0))
        else:
            row["t"] = draw(VALUE)
        hand = draw(st.sampled_from([None, "left", "right"]))
        if hand is not None:  # a tracked, pointing hand, so that what is edited below is scored
            tip = draw(st.tuples(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6), st.floats(0.0, 0.5)))
            row.update({f"{hand}_tip_{a}": v for a, v in zip("xyz", tip)})
            row.update({f"{hand}_dir_x": 0.8, f"{hand}_dir_y": 0.0, f"{hand}_dir_z": -0.6, f"{hand}_pointing": 1})
        for column in draw(st.lists(st.sampled_from(NUMBERS + FLAGS), max_size=4, unique=True)):
            row[column] = draw(VALUE)
        for column in draw(st.lists(st.sampled_from(sorted(row)), max_size=2, unique=True)):
            del row[column]
        if draw(st.booleans()):
            row["speech_text"] = draw(SPEECH)
        rows.append((row, draw(st.integers(0, 20))))
    return rows


def _number(v):
    """A field's value as the reader reads a number: a non-bool number, or text
    written as a plain number (no spaces); None otherwise."""
    if isinstance(v, bool):
        return None
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, str) and v == v.strip() and "_" not in v:
        try:
            return float(v)
        except ValueError:
            return None
    return None


def _empty(v) -> bool:
    return v is None or v == "" or (isinstance(v, float) and math.isnan(v))


def bad_columns(row, prev_t) -> set[str]:
    """Columns that make ``row`` one the filter must refuse, by the reader's rules
    (written here independently of its code): t present, a finite number and not
    before the previous row's; a sensor value empty, NaN or a finite number; a flag
    empty, 0, 1 or MISSING_BOOL (-1); speech text or empty."""
    bad = set()
    t = _number(row.get("t"))
    if t is None or not math.isfinite(t) or (prev_t is not None and t < prev_t):
        bad.add("t")
    for c in NUMBERS:
        if not _empty(row.get(c)) and (_number(row[c]) is None or math.isinf(_number(row[c]))):
            bad.add(c)
    for c in FLAGS:
        v = row.get(c)
        if not (_empty(v) or v in ("0", "1") or (not isinstance(v, str) and _number(v) in (0.0, 1.0, -1.0))
                or v is True or v is False):
            bad.add(c)
    if not (_empty(row.get("speech_text")) or isinstance(row["speech_text"], str)):
        bad.add("speech_text")
    return bad


@pytest.mark.parametrize("model", ["bf", "bf, geometry", "bf+tp+oa"])
def test_step_keeps_the_belief_a_distribution_or_refuses_the_row(setting, model):
    filters, base_rows = setting
    filt = filters[model]

    far = dict(base_rows[0], t=1.0, right_tip_x=1e300, right_tip_y=0.0, right_tip_z=0.1, right_dir_x=-1.0,
               right_dir_y=0.0, right_dir_z=-0.1, right_pointing=1)  # a point so far that its likelihood is 0

    @given(request=requests(base_rows))
    @example(request=[(far, 99), (dict(far), 99)])  # then held for no time: -inf evidence times 0 s
    @example(request=[(dict(base_rows[0], t=1.0), 99), (dict(base_rows[1], t=1e308), 99), (dict(base_rows[2], t=1e308), 0)])
    # nothing observed, then t - t_prev overflows: no evidence (0) held for an infinite time
    @example(request=[(dict(base_rows[0], t=-1e308, head_x=math.nan), 99), (dict(base_rows[1], t=1e308), 99)])
    def check(request):
        filt.reset()
        prev_t = None
        for row, exclude in request:
            before = filt.belief.copy()
            bad = bad_columns(row, prev_t)
            try:
                b = filt.step(row)
            except ValueError as exc:
                assert bad, f"refused a row the filter can fuse: {exc}"
                assert str(exc).startswith("BeliefFilter.step: ") and any(c in str(exc) for c in bad), (exc, bad)
                assert np.array_equal(filt.belief, before)  # the refused row changed nothing
                event("refused a row")
                continue
            assert not bad, f"fused a row it must refuse (bad: {sorted(bad)})"
            prev_t = float(row["t"])
            active = filt.active_
            assert b.shape == active.shape and np.isfinite(b).all() and (b >= 0).all()
            assert abs(b[active].sum() - 1.0) < 1e-9 and (b[~active] == 0).all()
            filt.decision()
            if exclude < active.size and active.sum() > 1 and active[exclude]:
                b = filt.exclude(filt.object_ids_[exclude])
                assert np.isfinite(b).all() and abs(b.sum() - 1.0) < 1e-9 and b[exclude] == 0
            event("fused a row")

    check()
