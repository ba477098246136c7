"""Top level: participants -> scenes, calibration sessions and requests ->
a :class:`~fusion.data.dataset.Dataset` plus the ground truth.

Seeding: ``np.random.SeedSequence(seed).spawn(participants)`` gives each
participant its own seed; that participant's person, scene, target order,
calibration, sampling noise and every request draw from children of it.  The
behaviour (timeline and truth) therefore does not depend on the sampling mode,
and participant k behaves the same whatever the number of participants.
"""
from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from fusion.data.dataset import Dataset, Table
from fusion.data.schema import CALIBRATION_COLUMNS, DATAPOINT_COLUMNS, OBJECT_COLUMNS, SCHEMA
from fusion.data.writer import write_dataset
from demo.participants import sampling as smp
from demo.participants.behaviour import simulate_request
from demo.participants.simulation_config import SAMPLING_EVENT, SimulationConfig
from demo.participants.person import sample_person
from demo.participants.scene import make_scene
from demo.participants.sensors import calibration_session, in_intervals, request_signals

TRUTH_FILE = "truth.json"
TRUTH_SCHEMA = "mrfetch-truth/1"

_ANGLES = ("head_roll", "head_pitch", "head_yaw")


def _decimals(name: str, cfg) -> int | None:
    out = cfg.output
    if name == "t":
        return out.time_decimals
    if name in _ANGLES:
        return out.angle_decimals
    if "_dir_" in name:
        return out.direction_decimals
    if name.startswith(("head_", "left_tip", "right_tip", "point_")) or name in ("x", "y", "z", "yaw"):
        return out.position_decimals
    return None


def _table(chunks: list[dict], columns, cfg) -> Table:
    out = {}
    for name, kind, _ in columns:
        parts = [c[name] for c in chunks]
        if kind == "str":
            arr = np.empty(sum(len(p) for p in parts), dtype=object)
            pos = 0
            for p in parts:
                arr[pos:pos + len(p)] = p
                pos += len(p)
        elif kind == "float":
            arr = np.concatenate(parts).astype(np.float64) if parts else np.zeros(0)
            d = _decimals(name, cfg)
            if d is not None:
                arr = np.round(arr, d)
        elif kind == "int":
            arr = np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, np.int64)
        else:
            arr = np.concatenate(parts).astype(np.int8) if parts else np.zeros(0, np.int8)
        out[name] = arr
    return Table(out)


def _targets(rng: np.random.Generator, ids: list[str], n: int) -> list[str]:
    """Targets in performed order: shuffled passes over the scene, never the
    same block twice in a row."""
    out: list[str] = []
    while len(out) < n:
        perm = [ids[i] for i in rng.permutation(len(ids))]
        if out and perm[0] == out[-1]:
            perm[0], perm[1] = perm[1], perm[0]
        out += perm
    return out[:n]


def participant_ids(n: int) -> list[str]:
    return [f"p{i + 1:02d}" for i in range(n)]


def simulate(config: SimulationConfig | None = None, seed: int = 0) -> tuple[Dataset, dict]:
    """Simulate ``config.participants`` participants of ``config.requests``
    requests each.  Returns the dataset and the ground truth (JSON-ready)."""
    cfg = config if config is not None else SimulationConfig()
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    root = np.random.SeedSequence(int(seed))
    objects, datapoints, calibration = [], [], []
    truth_parts = {}
    for pid, ps in zip(participant_ids(cfg.participants), root.spawn(cfg.participants)):
        s_person, s_scene, s_targets, s_calib, s_sample, *s_req = ps.spawn(5 + cfg.requests)
        person = sample_person(np.random.default_rng(s_person), pid, cfg.person, cfg.patterns)
        scene = make_scene(np.random.default_rng(s_scene), pid, cfg.scene.n_objects, cfg.scene.copies)
        objects.append({c: np.array([o.get(c, np.nan) for o in scene],
                                    dtype=object if k == "str" else float) for c, k, _ in OBJECT_COLUMNS})
        ids = [o["object_id"] for o in scene]
        targets = _targets(np.random.default_rng(s_targets), ids, cfg.requests)
        rng_sample = np.random.default_rng(s_sample)
        requests = []
        prev = None
        for k, (target, seed_k) in enumerate(zip(targets, s_req)):
            tl = simulate_request(seed_k, person, scene, target, prev, k, cfg)
            t = smp.row_times(tl, cfg.sampling, cfg.output)
            cols = request_signals(t, tl, person, cfg, rng_sample)
            n = len(t)
            cols["participant_id"] = np.full(n, pid, dtype=object)
            cols["request_id"] = np.full(n, k, dtype=np.int64)
            cols["t"] = t
            cols["speaking"] = _in(t, tl.phrases).astype(np.int8)
            hyp = np.array([""] + list(tl.hyp_texts), dtype=object)
            cols["speech_text"] = hyp[np.searchsorted(tl.hyp_times, t, side="right")]
            wiz = np.array(tl.wizard_ids, dtype=object)
            cols["wizard_guess_id"] = wiz[np.searchsorted(tl.wizard_times, t, side="right") - 1]
            cols["target_id"] = np.full(n, target, dtype=object)
            datapoints.append(cols)
            requests.append(tl.truth())
            prev = target
        if cfg.calibration:
            rng_cal = np.random.default_rng(s_calib)
            for modality in cfg.calib.modalities:
                cols = calibration_session(rng_cal, person, modality, cfg)
                n = len(cols["t"])
                pts = np.asarray(cfg.calib.points)[cols["point_index"]]
                cols["participant_id"] = np.full(n, pid, dtype=object)
                cols["modality"] = np.full(n, modality, dtype=object)
                cols["point_id"] = np.array([f"c{i:02d}" for i in range(len(cfg.calib.points))],
                                            dtype=object)[cols["point_index"]]
                cols["point_x"], cols["point_y"] = pts[:, 0], pts[:, 1]
                calibration.append(cols)
        truth_parts[pid] = {"person": person.to_json(), "lags": person.to_json()["lags"], "requests": requests}
    meta = {
        "schema": SCHEMA,
        "description": f"mrfetch simulator: {cfg.participants} participants x {cfg.requests} requests, seed {seed}"
                       + ("" if cfg.timing_link else ", timing link removed (null check)"),
        "sampling": cfg.sampling if cfg.sampling == SAMPLING_EVENT else _number(cfg.sampling),
        "simulator": {"seed": int(seed), "participants": cfg.participants, "requests": cfg.requests,
                      "timing_link": cfg.timing_link, "truth": TRUTH_FILE},
    }
    dataset = Dataset(
        meta,
        _table(objects, OBJECT_COLUMNS, cfg),
        _table(datapoints, DATAPOINT_COLUMNS, cfg),
        _table(calibration, CALIBRATION_COLUMNS, cfg) if cfg.calibration else None,
    )
    config_dump = asdict(cfg)
    config_dump.pop("sampling")  # the truth does not depend on how rows are sampled
    truth = {"schema": TRUTH_SCHEMA, "seed": int(seed), "timing_link": cfg.timing_link,
             "config": config_dump, "participants": truth_parts}
    return dataset, truth


def _in(t, phrases):
    return in_intervals(t, np.asarray(phrases, dtype=float).reshape(-1, 2))


def _number(x):
    x = float(x)
    return int(x) if x.is_integer() else x


def truth_json(truth: dict) -> str:
    return json.dumps(truth, separators=(",", ":"), allow_nan=False) + "\n"


def simulate_to(folder, config: SimulationConfig | None = None, seed: int = 0, *,
                compress: bool = False) -> Path:
    """Simulate and write the dataset folder with ``truth.json`` beside the
    CSV files (readers ignore it), all or nothing (see :func:`write_dataset`).
    Returns the folder."""
    dataset, truth = simulate(config, seed)
    return write_dataset(dataset, folder, compress=compress, extra={TRUTH_FILE: truth_json(truth)})


def read_truth(folder) -> dict:
    """The ground truth written beside a simulated dataset."""
    path = Path(folder) / TRUTH_FILE
    if not path.exists():
        raise FileNotFoundError(f"{path}: no simulator ground truth in this folder")
    return json.loads(path.read_text(encoding="utf-8"))
