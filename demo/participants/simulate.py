"""Top level: participants -> scenes, calibration sessions and requests ->
a :class:`~fusion.data.dataset.Dataset` plus the ground truth.

Each participant is a :class:`~demo.participants.reactive.ReactivePerson`
(the one ``make_participant(k, seed)`` gives) and each request is their
conversation with a :class:`~demo.participants.wizard.SimulatedWizard`; the
finished behaviour is then sampled into rows (event-sampled or fixed-rate), so
the behaviour (timeline and truth) does not depend on the sampling mode.

Seeding: ``np.random.SeedSequence(seed).spawn(participants)`` gives each
participant its own seed; that participant's person, scene, target order,
calibration and every request draw from children of it (the request's from
its own children: the person's phases, the wizard, the sensor noise, the null
check).  Participant k behaves the same whatever the number of participants.
"""
from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed

from demo.participants import sampling as smp
from demo.participants.null_check import untie
from demo.participants.reactive import ReactivePerson
from demo.participants.seeds import NOISE_STREAM, NULL_STREAM, WIZARD_STREAM, child_seed, participant_id
from demo.participants.sensors import datapoint_columns
from demo.participants.simulation_config import SAMPLING_EVENT, SimulationConfig
from demo.participants.wizard import SimulatedWizard, record_request
from fusion.data.dataset import Dataset, Table
from fusion.data.schema import CALIBRATION_COLUMNS, DATAPOINT_COLUMNS, OBJECT_COLUMNS, SCHEMA
from fusion.data.writer import write_dataset

TRUTH_FILE = "truth.json"
TRUTH_SCHEMA = "mrfetch-truth/2"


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
            d = smp.decimals(name, cfg.output)
            if d is not None:
                arr = np.round(arr, d)
        elif kind == "int":
            arr = np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, np.int64)
        else:
            arr = np.concatenate(parts).astype(np.int8) if parts else np.zeros(0, np.int8)
        out[name] = arr
    return Table(out)


def participant_ids(n: int) -> list[str]:
    return [participant_id(i) for i in range(n)]


def record_participant(person: ReactivePerson, cfg: SimulationConfig) -> tuple[list[dict], list[dict]]:
    """One participant's requests, each talked through with a simulated wizard:
    (datapoint columns per request, truth per request)."""
    columns, truths = [], []
    prev = None
    for k, target in enumerate(person.targets(cfg.requests)):
        seq = person.request_seed(k)
        wizard = SimulatedWizard(np.random.default_rng(child_seed(seq, WIZARD_STREAM)), person.scene, target,
                                 cfg.wizard)
        record_request(person, wizard, k, target)
        tl = person.timeline()
        if not cfg.timing_link:
            tl = untie(tl, np.random.default_rng(child_seed(seq, NULL_STREAM)), person.person, person.scene, prev, cfg)
        t = smp.row_times(tl, cfg.sampling, cfg.output)
        columns.append(datapoint_columns(t, tl, person.person, cfg,
                                         np.random.default_rng(child_seed(seq, NOISE_STREAM))))
        truths.append(tl.truth())
        prev = target
    return columns, truths


def simulate_participant(index: int, seed: int, cfg: SimulationConfig) -> tuple:
    """Participant ``index``'s part of the study: (their objects' columns, their
    requests' datapoint columns, their calibration columns or None, their truth)."""
    person = ReactivePerson(index, int(seed), cfg)
    objects = {c: np.array([o.get(c, np.nan) for o in person.objects], dtype=object if k == "str" else float)
               for c, k, _ in OBJECT_COLUMNS}
    columns, requests = record_participant(person, cfg)
    calibration = person.calibration_columns() if cfg.calibration else None
    lags = person.person.to_json()
    return objects, columns, calibration, {"person": lags, "lags": lags["lags"], "requests": requests}


def simulate(config: SimulationConfig | None = None, seed: int = 0, *, jobs: int = 1) -> tuple[Dataset, dict]:
    """Simulate ``config.participants`` participants of ``config.requests``
    requests each.  Returns the dataset and the ground truth (JSON-ready).
    ``jobs`` > 1 (or -1: all cores) simulates participants in that many joblib
    workers; each participant is seeded on its own, so the result is the same."""
    cfg = config if config is not None else SimulationConfig()
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if jobs == 1 or cfg.participants < 2:
        parts = [simulate_participant(index, seed, cfg) for index in range(cfg.participants)]
    else:
        parts = Parallel(n_jobs=jobs, backend="loky")(delayed(simulate_participant)(index, seed, cfg)
                                                      for index in range(cfg.participants))
    objects = [p[0] for p in parts]
    datapoints = [columns for p in parts for columns in p[1]]
    calibration = [p[2] for p in parts if p[2] is not None]
    truth_parts = {participant_id(index): p[3] for index, p in enumerate(parts)}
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
    if cfg.speech.spatial_share == 0:  # true spatial phrases off: their settings do nothing (and today's bytes stay)
        for name in SPATIAL_SETTINGS:
            config_dump["speech"].pop(name)
    truth = {"schema": TRUTH_SCHEMA, "seed": int(seed), "timing_link": cfg.timing_link,
             "config": config_dump, "participants": truth_parts}
    return dataset, truth


# SpeechConfig's settings of the true spatial phrases (simulate --spatial-share).
SPATIAL_SETTINGS = ("spatial_share", "p_relative_spatial", "p_wrong_side")


def _number(x):
    x = float(x)
    return int(x) if x.is_integer() else x


def truth_json(truth: dict) -> str:
    return json.dumps(truth, separators=(",", ":"), allow_nan=False) + "\n"


def simulate_to(folder, config: SimulationConfig | None = None, seed: int = 0, *,
                compress: bool = False, jobs: int = 1) -> Path:
    """Simulate and write the dataset folder with ``truth.json`` beside the
    CSV files (readers ignore it), all or nothing (see :func:`write_dataset`);
    ``jobs`` as :func:`simulate`.  Returns the folder."""
    dataset, truth = simulate(config, seed, jobs=jobs)
    return write_dataset(dataset, folder, compress=compress, extra={TRUTH_FILE: truth_json(truth)})


def read_truth(folder) -> dict:
    """The ground truth written beside a simulated dataset."""
    path = Path(folder) / TRUTH_FILE
    if not path.exists():
        raise FileNotFoundError(f"{path}: no simulator ground truth in this folder")
    return json.loads(path.read_text(encoding="utf-8"))
