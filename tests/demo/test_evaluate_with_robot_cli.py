"""`mrfetch evaluate --with-robot`: the robot-cost table, plot and JSON beside the plain evaluation."""
from __future__ import annotations

import json
import warnings

from demo.cli import main
from demo.participants.simulate import simulate
from demo.participants.simulation_config import SimulationConfig
from fusion.data.writer import write_dataset
from fusion.temporal.tp_model import TemporalPriorWarning


def test_with_robot_adds_costs_to_the_plain_evaluation(tmp_path, capsys):
    ds, _ = simulate(SimulationConfig(participants=3, requests=3), seed=1)
    folder = write_dataset(ds, tmp_path / "ds")
    out = tmp_path / "out"
    with warnings.catch_warnings():
        # three tiny participants leave some event types without a prior (reported, not scored)
        warnings.simplefilter("ignore", TemporalPriorWarning)
        rc = main(["evaluate", str(folder), "--with-robot", "--quiet", "--json", str(tmp_path / "ev.json"),
                   "--out", str(out)])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "robot time on wrong" in printed and "Table 1" in printed
    doc = json.loads((tmp_path / "ev.json").read_text())
    assert set(doc["models"]) == {"bf", "bf+tp", "bf+tp+oa"}
    rob = doc["robot"]
    assert rob["n_participants"] == 3 and set(rob["models"]) == {"bf", "bf+tp", "bf+tp+oa"}
    assert (out / "robot_cost.png").stat().st_size > 1000
