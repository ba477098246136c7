"""The live loop with the simulator's people (demo/participants/reactive.py): the
temporal prior brings the handover sooner, and only because the people time their
looks and points to their words (the null check)."""
from __future__ import annotations

import pytest

from demo.loop.commit_policy import ThresholdPolicy
from demo.loop.interactive import InteractConfig
from demo.loop.interactive_report import model_tests, per_model
from demo.loop.interactive_session import DEFAULT_PERSON_MODEL, run_people
from demo.loop.fitting import fit_interactive
from demo.participants.simulate import simulate
from demo.participants.simulation_config import SimulationConfig
from tests.demo.scripted_people import untimed

MODELS = ("bf", "bf+tp")
PEOPLE, REQUESTS = 12, 10


def _run(person_model, timing_link: bool, participants: int = 12, requests: int = 12):
    train, _ = simulate(SimulationConfig(participants=participants, requests=requests, timing_link=timing_link), seed=0)
    fitted = fit_interactive(train, MODELS, cache=False)
    runs = run_people(person_model, PEOPLE, 0, fitted, REQUESTS, {m: ThresholdPolicy() for m in MODELS},
                      config=InteractConfig(planning_time_s=0.05), progress=False)
    tests = {t["metric"]: t for t in model_tests(per_model(runs, MODELS))}
    return tests["time_to_handover"]


@pytest.mark.slow
def test_bf_tp_reaches_the_handover_sooner_than_bf():
    t = _run(DEFAULT_PERSON_MODEL, timing_link=True)
    assert t["a"] == "bf" and t["b"] == "bf+tp" and t["alternative"] == "less"
    assert t["mean_diff"] < -1.0 and t["p"] < 0.01, t


@pytest.mark.slow
def test_null_check_people_not_timed_to_speech_give_no_significant_gain():
    """The models fitted on recordings without the timing link, the people untied live
    (tests/demo/scripted_people.UntimedPerson): BF+TP 2.7 s slower than BF (p = 0.87 for
    "sooner").  With the same models and the people left timed, BF+TP is 1.8 s faster
    (p = 0.11 on these sizes, too few people to call).  The check fails when BF+TP gains
    for a reason other than timing (tried: BF+TP committing at 0.6 instead of 0.85)."""
    t = _run(untimed, timing_link=False, participants=30, requests=8)
    assert t["n"] == PEOPLE
    assert t["p"] > 0.05, t
