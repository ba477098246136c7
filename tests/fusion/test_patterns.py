"""The temporal patterns recovered from simulated data match the simulator's truth,
and `mrfetch patterns` works end to end."""
from __future__ import annotations

import json

import numpy as np
import pytest

from demo.participants.simulate import simulate
from demo.participants.simulation_config import SimulationConfig
from fusion.evaluation.folds import prepare
from fusion.temporal.patterns import describe_patterns, fixation_segments, population_priors, word_levels


@pytest.fixture(scope="module")
def study():
    ds, truth = simulate(SimulationConfig(), seed=0)  # the default study: 30 x 20, event-sampled
    prep = prepare(ds)
    return ds, truth, prep, population_priors(prep)


def _truth_lags(truth):
    """Population mean lag of each pattern as a recording can see it: onsets as the
    tracker flags them, words at the time the recogniser first shows them."""
    lags = {}
    for p in truth["participants"].values():
        for r in p["requests"]:
            for inst in r["patterns"]:
                rec = inst.get("speech_recognised")
                shift = 0.0 if inst["speech_event"] == "onset" else (None if rec is None else rec - inst["speech_time"])
                if shift is None:
                    continue
                if inst.get("head_lag_flagged") is not None and inst.get("head_owner"):
                    lags.setdefault((inst["pattern"], "head"), []).append(inst["head_lag_flagged"] + shift)
                if inst.get("point_lag_flagged") is not None and inst.get("point_owner"):
                    lags.setdefault((inst["pattern"], inst["hand"]), []).append(inst["point_lag_flagged"] + shift)
    return {k: float(np.mean(v)) for k, v in lags.items()}


def test_recovered_lags_match_the_simulators_truth(study):
    ds, truth, prep, tp = study
    truth_lags = _truth_lags(truth)
    found = {(p.event, p.modality): p.recognised_lag_s for p in describe_patterns(tp, delay=0.0)}
    checks = {("P1", "head"): ("onset", "head"), ("P2", "head"): ("deictic", "head"),
              ("P2", "left"): ("deictic", "left"), ("P2", "right"): ("deictic", "right"),
              ("P3", "head"): ("attribute", "head")}
    for key, where in checks.items():
        # a hand points in ~150 (left) to ~330 (right) instances, a head fixes in 500+: the
        # pointing lags are recovered less tightly (seeds 0-3: left -0.12..+0.01 s, head within 0.08 s)
        tol = 0.1 if where[1] == "head" else 0.15
        assert abs(found[where] - truth_lags[key]) < tol, (key, found[where], truth_lags[key])


def test_patterns_command_prints_patterns_and_draws_a_timeline(tmp_path, capsys):
    from demo.cli import main
    from fusion.data.writer import write_dataset

    ds, _ = simulate(SimulationConfig(participants=6, requests=8), seed=2)
    folder = write_dataset(ds, tmp_path / "ds")
    out = tmp_path / "renders"
    rc = main(["patterns", str(folder), "--out", str(out), "--persons", "--json", str(tmp_path / "p.json"),
               "--beliefs", "bf+tp,bf+tp+sl"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "head fixation" in text and "speech onset" in text and "Person dependence" in text
    doc = json.loads((tmp_path / "p.json").read_text())
    assert doc["patterns"] and len(doc["persons"]) >= 6
    png = list(out.glob("timeline_*.png"))
    assert len(png) == 1 and png[0].stat().st_size > 5000


def test_a_fixation_box_is_drawn_only_for_a_real_fixation():
    t = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.05, 2.1, 3.0])
    flag = np.array([1, 1, 1, 1, 0, 1, 0, 0], bool)
    points = np.array([[0.0, 0.0], [0.01, 0.0], [0.2, 0.0], [0.21, 0.01], [0.5, 0.5], [0.5, 0.5], [0.3, 0.3],
                       [0.3, 0.3]])
    # the head moved 20 cm without the flag dropping: two fixations; the 0.05 s flag is spurious
    assert fixation_segments(t, flag, points, 3.0) == [(0, 0.0, 1.0), (2, 1.0, 2.0)]


def test_words_are_placed_on_text_rows_without_overlap():
    extents = [(0.0, 1.0), (0.5, 1.5), (1.2, 2.0), (1.4, 2.2), (2.5, 3.0)]
    levels = word_levels(extents, gap=0.1)
    assert levels == [0, 1, 0, 2, 0]
    for lvl in set(levels):
        row = sorted(e for e, l in zip(extents, levels) if l == lvl)
        assert all(b[0] >= a[1] + 0.1 for a, b in zip(row, row[1:]))
