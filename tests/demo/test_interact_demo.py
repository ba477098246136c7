"""``mrfetch demo --interactive``: the demo with a simulated person who reacts to the
robot's own previews; previews, clip and summary as the replayed demo, and the
table says what the person said after each preview."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from demo.cli.main import main
from demo.loop.session_report import SAID, SUMMARY_JSON
from demo.participants.simulate import simulate_to
from demo.participants.simulation_config import SimulationConfig
from demo.view.sources import demo_timeline


def test_mrfetch_demo_interactive(tmp_path, capsys):
    folder = simulate_to(tmp_path / "ds", SimulationConfig(participants=6, requests=8), seed=1)
    out = tmp_path / "live"
    rc = main(["demo", "--dataset", str(folder), "--interactive", "--requests", "2", "--model", "bf+tp", "--seed", "1",
               "--out", str(out), "--no-cache", "--no-overview"])
    assert rc == 0
    printed = capsys.readouterr().out
    doc = json.loads((out / SUMMARY_JSON).read_text())
    assert doc["session"]["interactive"]["person_model"] == "demo.participants.reactive:make_participant"
    reqs = doc["requests"]
    assert len(reqs) == 2 and all(r["participant_id"] == "p01" for r in reqs)
    assert SAID in printed and "s live" in printed
    for r in reqs:
        assert r["attempts"], r
        for a in r["attempts"]:
            assert Path(a["preview_png"]).is_file()
            assert a["said"] and f'"{a["said"]}"' in printed
            # a right preview is confirmed, a wrong one rejected (docs/simulator.md's reactions)
            first_word = a["said"].split()[0]
            assert (first_word in ("yes", "yeah")) if a["correct"] else (first_word not in ("yes", "yeah"))
        if r["outcome"] == "handed_over":
            assert r["attempts"][-1]["correct"] and r["execution"]["success"]
    handed = [r for r in reqs if r["outcome"] == "handed_over"]
    assert handed and Path(handed[0]["clip"]).is_file()  # the clip of the first right pick
    # mrfetch view OUT: the session as the person and the robot had it (demo/loop/session_record.py)
    assert doc["session"]["recorded"] == {"dataset": "dataset", "beliefs": "beliefs.npz"}
    for r in reqs:
        tl = demo_timeline(out, r["request_id"])
        assert [g.object_id for g in tl.guesses] == [a["object_id"] for a in r["attempts"]]
        for g, a in zip(tl.guesses, r["attempts"]):
            assert g.belief == pytest.approx(a["belief"])
