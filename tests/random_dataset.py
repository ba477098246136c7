"""A random dataset in the mrfetch-dataset/1 format, for the tests and benchmarks (not shipped).

For tests and benchmarks of the reader, writer and validator: the values obey
the format (types, request structure, ids in the scene) but mean nothing.
"""
from __future__ import annotations

import numpy as np

from fusion.data.dataset import Dataset, Table
from fusion.data.schema import CALIBRATION_COLUMNS, DATAPOINT_COLUMNS, MISSING_BOOL, OBJECT_COLUMNS, SCHEMA

_WORDS = np.array(["the", "red", "blue", "brick", "small", "large", "one", "left", "of", "that",
                   "cylinder", "cube", "green", "yellow", "next", "to", "\"big\"", "a,b", "é"], dtype=object)


def _sensor_values(rng: np.random.Generator, n: int, kind: str, nan_rate: float,
                   decimals: int | None = None) -> np.ndarray:
    if kind == "float":
        v = rng.normal(size=n)
        if decimals is not None:
            v = np.round(v, decimals)
        v[rng.random(n) < nan_rate] = np.nan
        return v
    v = rng.integers(0, 2, n).astype(np.int8)
    v[rng.random(n) < nan_rate] = MISSING_BOOL
    return v


def random_dataset(rng: np.random.Generator, *, participants: int = 2, objects: int = 4, requests: int = 2,
                   rows_per_request: int = 5, calibration_rows: int = 6, nan_rate: float = 0.2,
                   tricky_text: bool = True, decimals: int | None = None) -> Dataset:
    """A valid dataset with ``participants * requests * rows_per_request`` datapoints.
    ``tricky_text`` puts commas, quotes and non-ASCII letters in speech_text;
    ``decimals`` rounds the sensor values (as real trackers and the simulator do)."""
    pids = [f"p{k:02d}" for k in range(participants)]
    ob_pid = np.repeat(np.array(pids, dtype=object), objects)
    ob_id = np.array([f"o{j}" for _ in pids for j in range(objects)], dtype=object)
    m = len(ob_pid)
    obj = {
        "participant_id": ob_pid,
        "object_id": ob_id,
        "x": rng.uniform(-0.3, 0.3, m),
        "y": rng.uniform(-0.5, 0.5, m),
        "z": np.full(m, 0.015),
        "colour": rng.choice(np.array(["red", "blue", "green", "yellow"], dtype=object), m),
        "shape": rng.choice(np.array(["brick", "cube", "cylinder"], dtype=object), m),
        "size": rng.choice(np.array(["small", "large"], dtype=object), m),
        "yaw": rng.uniform(-np.pi, np.pi, m),
    }
    assert [c for c, _, _ in OBJECT_COLUMNS] == list(obj)

    r = rows_per_request
    n = participants * requests * r
    dp: dict[str, np.ndarray] = {
        "participant_id": np.repeat(np.array(pids, dtype=object), requests * r),
        "request_id": np.tile(np.repeat(np.arange(requests, dtype=np.int64), r), participants),
        "t": np.tile(np.cumsum(rng.uniform(0.0, 0.05, r)), participants * requests),
    }
    if decimals is not None:
        dp["t"] = np.round(dp["t"], 3)
    for col, kind, _ in DATAPOINT_COLUMNS[3:]:
        if col in ("speaking", "speech_text", "target_id", "wizard_guess_id"):
            continue
        dp[col] = _sensor_values(rng, n, kind, nan_rate if col != "head_x" else 0.0, decimals)
    dp["speaking"] = _sensor_values(rng, n, "bool", 0.05)
    words = _WORDS if tricky_text else _WORDS[:16]
    text = np.empty(n, dtype=object)
    nwords = rng.integers(0, 6, n)
    picks = rng.integers(0, len(words), (n, 5))
    for i in range(n):
        text[i] = " ".join(words[picks[i, : nwords[i]]])
    dp["speech_text"] = text
    targets = rng.integers(0, objects, participants * requests)
    dp["target_id"] = np.repeat(np.array([f"o{j}" for j in targets], dtype=object), r)
    guesses = np.array([f"o{j}" for j in rng.integers(0, objects, n)], dtype=object)
    guesses[rng.random(n) < 0.5] = ""
    dp["wizard_guess_id"] = guesses
    assert set(dp) == {c for c, _, _ in DATAPOINT_COLUMNS}
    dp = {c: dp[c] for c, _, _ in DATAPOINT_COLUMNS}

    k = participants * calibration_rows
    cal: dict[str, np.ndarray] = {
        "participant_id": np.repeat(np.array(pids, dtype=object), calibration_rows),
        "modality": np.tile(np.repeat(np.array(["head", "left", "right"], dtype=object),
                                      -(-calibration_rows // 3))[:calibration_rows], participants),
        "point_id": np.tile(np.array([f"c{j % 2}" for j in range(calibration_rows)], dtype=object), participants),
        "point_x": rng.uniform(-0.3, 0.3, k),
        "point_y": rng.uniform(-0.5, 0.5, k),
        "t": np.tile(np.arange(calibration_rows) * 0.1, participants),
    }
    for col, kind, _ in CALIBRATION_COLUMNS[6:]:
        cal[col] = _sensor_values(rng, k, kind, nan_rate, decimals)
    meta = {"schema": SCHEMA, "description": "random test dataset", "sampling": "event"}
    return Dataset(meta, Table(obj), Table(dp), Table(cal) if calibration_rows else None)
