"""The first decision of one request, from the filter (checked against the live
BeliefFilter stepped row by row) and from the wizard (read off the recording)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from demo.participants.simulate import simulate
from demo.participants.simulation_config import SimulationConfig
from fusion.config import FilterConfig
from fusion.evaluation.first_decision import FirstDecision, filter_first_decision, wizard_first_decision
from fusion.evaluation.folds import prepare
from fusion.filter.belief_filter import BeliefFilter
from fusion.filter.bf_model import BFModel
from fusion.filter.calibration import Calibration


@pytest.fixture(scope="module")
def small():
    ds, _ = simulate(SimulationConfig(participants=3, requests=4), seed=5)
    return ds, prepare(ds, FilterConfig())


def _live_first_decision(ds, prep, k, config, threshold=None):
    """Row, guess, belief and beliefs of the first decision of request k, by the live filter."""
    pid = ds.requests.participant_id[k]
    held = prep.participants.index(pid)
    model = BFModel(config).fit([p for i, p in enumerate(prep.parts) if i != held])
    objs = [ds.objects_of(pid).row(i) for i in range(prep.parts[held].n_objects)]
    live = BeliefFilter(objs, model, Calibration().fit(ds.calibration_of(pid), pid), config).reset()
    tab = ds.request_rows(k)
    for i in range(len(tab)):
        b = live.step(tab.row(i))
        d = live.decision(threshold)
        if d is not None:
            return i, d[0], d[1], dict(zip(live.object_ids_, b)), True
    j = int(np.argmax(b))
    return len(tab) - 1, live.object_ids_[j], float(b[j]), dict(zip(live.object_ids_, b)), False


@pytest.mark.parametrize("k", range(6))
@pytest.mark.parametrize("threshold", [None, 0.6])
def test_filter_first_decision_is_the_live_filters(small, k, threshold):
    ds, prep = small
    config = FilterConfig()
    got = filter_first_decision(ds, k, threshold, model="bf", config=config, prepared=prep)
    row, guess, belief, beliefs, voluntary = _live_first_decision(ds, prep, k, config, threshold)
    assert (got.row, got.guess_id, got.voluntary) == (row, guess, voluntary)
    assert got.belief == pytest.approx(belief, abs=1e-9)
    assert got.beliefs.keys() == beliefs.keys()
    np.testing.assert_allclose([got.beliefs[o] for o in beliefs], list(beliefs.values()), atol=1e-9)
    assert got.source == f"filter (bf, {'voluntary' if voluntary else 'forced'})"


def test_wizard_first_decision_is_the_first_new_wizard_guess(small):
    ds, _ = small
    for k in range(len(ds.requests)):
        guesses = list(ds.request_rows(k)["wizard_guess_id"])
        i = next(i for i, g in enumerate(guesses) if g)
        d = wizard_first_decision(ds, k)
        assert d == FirstDecision(i, guesses[i], {}, "wizard", d.belief, True) and math.isnan(d.belief)
