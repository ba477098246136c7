"""Participant simulator: scenes, reproducibility, calibration to the paper's
recording, ground truth consistent with the signals, the timing-link null check."""
from __future__ import annotations

import json

import numpy as np
import pytest

from fusion.data.io import read_dataset, write_dataset
from fusion.simulator.config import SimulationConfig
from fusion.simulator.scene import make_scene
from fusion.simulator.simulate import TRUTH_FILE, simulate, simulate_to, truth_json
from robot_assets import catalog


def small(**kw) -> SimulationConfig:
    base = dict(participants=3, requests=4)
    base.update(kw)
    return SimulationConfig(**base)


@pytest.fixture(scope="module")
def event_run():
    return simulate(small(), seed=3)


def test_every_block_has_a_twin_spaced_and_in_reach(rng):
    for k in range(20):
        rows = make_scene(rng, f"p{k}")
        assert len(rows) >= 12
        kinds = [(r["colour"], r["shape"], r["size"]) for r in rows]
        assert all(kinds.count(x) >= 2 for x in kinds)
        assert all(r["colour"] in catalog.COLOURS and r["shape"] in catalog.SHAPES and r["size"] in catalog.SIZES
                   for r in rows)
        xy = np.array([[r["x"], r["y"]] for r in rows])
        assert np.all((xy[:, 0] >= catalog.WORKSPACE_X[0]) & (xy[:, 0] <= catalog.WORKSPACE_X[1]))
        assert np.all((xy[:, 1] >= catalog.WORKSPACE_Y[0]) & (xy[:, 1] <= catalog.WORKSPACE_Y[1]))
        for i in range(len(rows)):
            for j in range(len(rows)):
                if i != j:
                    assert _gap(rows[i], rows[j]) >= 0.01, (rows[i], rows[j])


def _gap(a: dict, b: dict) -> float:
    """Smallest distance from a's footprint outline (densely sampled) to b's
    footprint rectangle, computed in b's own frame."""
    ga, gb = catalog.geometry(a["shape"], a["size"]), catalog.geometry(b["shape"], b["size"])
    s = np.linspace(-0.5, 0.5, 41)
    hl, hw = ga.length, ga.width
    outline = np.concatenate([np.column_stack([s * hl, np.full_like(s, hw / 2)]),
                              np.column_stack([s * hl, np.full_like(s, -hw / 2)]),
                              np.column_stack([np.full_like(s, hl / 2), s * hw]),
                              np.column_stack([np.full_like(s, -hl / 2), s * hw])])
    ca, sa = np.cos(a["yaw"]), np.sin(a["yaw"])
    world = outline @ np.array([[ca, sa], [-sa, ca]]) + (a["x"], a["y"])
    cb, sb = np.cos(b["yaw"]), np.sin(b["yaw"])
    local = (world - (b["x"], b["y"])) @ np.array([[cb, -sb], [sb, cb]])
    dx = np.maximum(np.abs(local[:, 0]) - gb.length / 2, 0.0)
    dy = np.maximum(np.abs(local[:, 1]) - gb.width / 2, 0.0)
    inside = (np.abs(local[:, 0]) <= gb.length / 2) & (np.abs(local[:, 1]) <= gb.width / 2)
    return 0.0 if inside.any() else float(np.min(np.hypot(dx, dy)))


def test_same_seed_same_bytes(tmp_path):
    a = simulate_to(tmp_path / "a", small(participants=2, requests=3), seed=5)
    b = simulate_to(tmp_path / "b", small(participants=2, requests=3), seed=5)
    c = simulate_to(tmp_path / "c", small(participants=2, requests=3), seed=6)
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert (a / "datapoints.csv").read_bytes() != (c / "datapoints.csv").read_bytes()


def test_event_and_fixed_rate_share_the_behaviour(event_run):
    _, truth_event = event_run
    ds60, truth60 = simulate(small(sampling=60), seed=3)
    assert truth_json(truth_event) == truth_json(truth60)
    # 60 Hz rows: every 1/60 s from 0 to the end of each request
    for k in range(len(ds60.requests)):
        t = ds60.request_rows(k)["t"]
        req = truth60["participants"][ds60.requests.participant_id[k]]["requests"][ds60.requests.request_id[k]]
        assert t[0] == 0.0 and t[-1] == pytest.approx(req["duration"], abs=1e-4)
        assert np.allclose(np.diff(t)[:-1], 1 / 60, atol=1e-4)


def test_written_dataset_reads_back(tmp_path, event_run):
    ds, truth = event_run
    folder = write_dataset(ds, tmp_path / "d")
    (folder / TRUTH_FILE).write_text(truth_json(truth))
    back = read_dataset(folder)
    assert back.equals(ds)
    assert json.loads((folder / TRUTH_FILE).read_text()) == json.loads(truth_json(truth))
