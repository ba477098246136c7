"""``mrfetch interact``: the JSON the issue lists, Markdown, atomic writes, and
clear errors for a --person-model that cannot be loaded."""
from __future__ import annotations

import json

import pytest

from demo.cli.main import main
from demo.participants.simulate import simulate_to
from demo.participants.simulation_config import SimulationConfig
from fusion.data.reader import read_dataset
from tests.demo.scripted_people import REPLAY_ENV

MODEL_KEYS = {"success_rate", "attempts_mean", "wrong_attempts_mean", "time_to_handover_mean", "time_to_handover_se",
              "decision_time_first_mean", "robot_motion_s_mean", "wrong_motion_s_mean", "wrong_ee_path_m_mean",
              "gave_up_share", "per_participant"}
TEST_KEYS = {"a", "b", "protocol", "metric", "alternative", "n", "mean_diff", "statistic", "df", "p", "note"}
@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return simulate_to(tmp_path_factory.mktemp("ds"), SimulationConfig(participants=6, requests=8), seed=1)


@pytest.mark.parametrize("spec, message", [
    ("no_such_module_x:make", "cannot import 'no_such_module_x'"),
    ("demo.participants.replay:nope", "demo.participants.replay has no function 'nope'"),
    ("justtext", "--person-model must look like MODULE:FUNCTION, got 'justtext'"),
])
def test_person_model_that_cannot_be_loaded(spec, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["interact", "--person-model", spec])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_person_model_that_makes_no_participant(folder, capsys):
    code = main(["interact", str(folder), "--participants", "1", "--requests", "1", "--quiet",
                 "--person-model", "tests.demo.scripted_people:not_a_person"])
    assert code == 2
    err = capsys.readouterr().err
    assert "not a Participant (missing: participant_id, objects, calibration, start, next_row, show" in err


PER_REQUEST_KEYS = {"participant_id", "request_id", "outcome", "attempts", "wrong_attempts", "handed_over_id",
                    "time_to_handover"}


def test_interact_writes_the_json_the_issue_lists(folder, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv(REPLAY_ENV, str(folder))
    out, md = tmp_path / "i.json", tmp_path / "i.md"
    code = main(["interact", str(folder), "--participants", "3", "--requests", "3", "--quiet", "--planning-time",
                 "0.05", "--person-model", "tests.demo.scripted_people:replayed", "--json", str(out),
                 "--markdown", str(md), "--no-cache"])
    assert code == 0
    doc = json.loads(out.read_text())
    for key in ("models", "tests", "participants", "requests", "seed", "policy", "threshold"):
        assert key in doc
    assert (doc["participants"], doc["requests"], doc["seed"], doc["policy"], doc["threshold"]) == (3, 3, 0,
                                                                                                   "threshold", 0.85)
    assert set(doc["models"]) == {"bf", "bf+tp", "bf+tp+oa"}
    for m, s in doc["models"].items():
        assert MODEL_KEYS <= set(s)
        for k in ("success_rate", "gave_up_share"):
            assert 0.0 <= s[k] <= 1.0
        assert len(s["per_participant"]) == 3
        assert [p["participant_id"] for p in s["per_participant"]] == ["p01", "p02", "p03"]
        assert [(r["participant_id"], r["request_id"]) for r in s["per_request"]] == [
            (p, r) for p in ("p01", "p02", "p03") for r in range(3)]
        assert all(set(r) == PER_REQUEST_KEYS for r in s["per_request"])
        assert set(s["answers"]) >= {"heard_yes", "heard_no", "no_answer", "misread", "misread_rate"}
    # out of sample: each person was served by models fitted on the folder's other participants
    everyone = read_dataset(folder).participants
    assert doc["training"] == {p: [q for q in everyone if q != p] for p in ("p01", "p02", "p03")}
    assert {(t["a"], t["b"], t["metric"]) for t in doc["tests"]} == {
        ("bf", "bf+tp", "time_to_handover"), ("bf", "bf+tp", "success"),
        ("bf+tp", "bf+tp+oa", "time_to_handover"), ("bf+tp", "bf+tp+oa", "success")}
    for t in doc["tests"]:
        assert set(t) == TEST_KEYS and t["protocol"] == "interactive"
        assert t["alternative"] == ("less" if t["metric"] == "time_to_handover" else "greater")
    assert "| BF+TP |" in md.read_text()
    assert not list(tmp_path.glob(".*tmp*"))  # written beside, then renamed
    assert "Time to handover" in capsys.readouterr().out


def test_interact_sweep_and_the_cost_policy(folder, tmp_path, capsys, monkeypatch):
    """--policy cost --sweep: the sweep's PNG and JSON, the learned constants, and the
    comparison with the best fixed threshold with its paired tests."""
    monkeypatch.setenv(REPLAY_ENV, str(folder))
    # a cache of this test's own instead of --no-cache: the cost run and the sweep's
    # runs plan each person's picks once (the planning time is fixed); three thresholds, not five
    monkeypatch.setenv("MRFETCH_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "i.json"
    code = main(["interact", str(folder), "--participants", "3", "--requests", "2", "--quiet", "--planning-time",
                 "0.05", "--person-model", "tests.demo.scripted_people:replayed", "--models", "bf,bf+tp",
                 "--policy", "cost", "--sweep", "--sweep-step", "0.4", "--out", str(tmp_path), "--json", str(out)])
    assert code == 0
    doc = json.loads(out.read_text())
    assert doc["policy"] == "cost" and set(doc["cost_policy"]) == {"p01", "p02", "p03"}  # a policy per fold
    assert all(set(c) == {"bf", "bf+tp"} for c in doc["cost_policy"].values())
    assert doc["sweep"]["thresholds"] == [0.2, 0.6, 0.99]  # from the default 0.2
    sweep = json.loads((tmp_path / "interact_sweep.json").read_text())
    assert sweep == doc["sweep"]
    assert (tmp_path / "interact_sweep.png").stat().st_size > 1000
    for m in ("bf", "bf+tp"):
        c = doc["policy_comparison"][m]
        assert c["best_threshold"] == doc["sweep"]["best"][m]["threshold"] in (0.2, 0.6, 0.99)
        assert {t["metric"] for t in c["tests"]} == {"time_to_handover", "success"}
        assert all(t["model"] == m and t["b"].endswith(" cost") for t in c["tests"])
    assert "best fixed threshold" in capsys.readouterr().out


@pytest.mark.filterwarnings("ignore::fusion.filter.calibration.CalibrationFallbackWarning")  # a scripted person
def test_interact_renders_the_previews(folder, tmp_path, monkeypatch):
    monkeypatch.setenv(REPLAY_ENV, str(folder))
    code = main(["interact", str(folder), "--participants", "1", "--requests", "1", "--quiet", "--models", "bf",
                 "--person-model", "tests.demo.scripted_people:scripted", "--renders", str(tmp_path / "r"),
                 "--json", str(tmp_path / "i.json"), "--no-cache"])
    assert code == 0
    doc = json.loads((tmp_path / "i.json").read_text())
    n = doc["models"]["bf"]["per_participant"][0]["previews"]
    pngs = sorted((tmp_path / "r" / "bf").glob("p01_r0_a*_first_person.png"))
    assert n >= 1 and len(pngs) == n
