"""Randomly corrupted datasets: the reader raises DatasetError or returns exactly
what the files say (checked against an independent csv-module parse), and the
rules it accepted hold (checked independently in plain Python)."""
from __future__ import annotations

import csv
import gzip
import io
import json
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from fusion.data.reader import inspect_dataset, read_dataset
from fusion.data.schema import COLUMNS, MISSING_BOOL, DatasetError

HANDMADE = Path(__file__).parents[1] / "data" / "handmade"
FILES = ["meta.json", "objects.csv", "datapoints.csv", "calibration.csv"]
JUNK = st.sampled_from(["", "x", "nan", "1e999", "-", "1.5", "2", "0", "a1", "b2", '"', ",", "\n", "é", " 1",
                        "1_0", "\x00", "inf", "99999999999999999999", "alice", "bob", "event"])


def _corrupt(data: bytes, draw) -> bytes:
    op = draw(st.sampled_from(["flip", "delete_line", "duplicate_line", "swap_fields", "replace_field",
                               "truncate", "insert"]))
    if not data:
        return data
    if op == "flip":
        i = draw(st.integers(0, len(data) - 1))
        return data[:i] + bytes([draw(st.integers(0, 255))]) + data[i + 1:]
    if op == "truncate":
        return data[: draw(st.integers(0, len(data) - 1))]
    if op == "insert":
        i = draw(st.integers(0, len(data)))
        return data[:i] + draw(JUNK).encode() + data[i:]
    lines = data.split(b"\n")
    k = draw(st.integers(0, len(lines) - 1))
    if op == "delete_line":
        del lines[k]
    elif op == "duplicate_line":
        lines.insert(draw(st.integers(0, len(lines))), lines[k])
    else:
        fields = lines[k].split(b",")
        i, j = draw(st.integers(0, len(fields) - 1)), draw(st.integers(0, len(fields) - 1))
        if op == "swap_fields":
            fields[i], fields[j] = fields[j], fields[i]
        else:
            fields[i] = draw(JUNK).encode()
        lines[k] = b",".join(fields)
    return b"\n".join(lines)


def _independent_parse(path: Path) -> list[list[str]]:
    data = path.read_bytes()
    if path.name.endswith(".gz"):
        data = gzip.decompress(data)
    return list(csv.reader(io.StringIO(data.decode("utf-8-sig"), newline=""), strict=True))


def _expected(text: str, kind: str):
    if kind == "str":
        return text
    if kind == "int":
        return int(text)
    if kind == "bool":
        return {"0": 0, "1": 1, "": MISSING_BOOL}[text]
    return math.nan if text == "" else float(text)


def _same(a, b) -> bool:
    if isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b))
    return a == b


def _check_equal_to_files(folder: Path, ds) -> None:
    assert ds.meta == json.loads((folder / "meta.json").read_text(encoding="utf-8-sig"))
    for name in ("objects", "datapoints", "calibration"):
        paths = [p for p in (folder / f"{name}.csv", folder / f"{name}.csv.gz") if p.exists()]
        table = getattr(ds, name)
        if not paths:
            assert table is None
            continue
        rows = _independent_parse(paths[0])
        header, body = rows[0], rows[1:]
        assert len(table) == len(body)
        for col, kind, _ in COLUMNS[name]:
            if col not in header:
                assert col == "yaw" and np.isnan(table[col]).all()
                continue
            j = header.index(col)
            got = table[col].tolist()
            for r, value in zip(body, got):
                assert _same(value, _expected(r[j], kind)), (name, col, r[j], value)


def _check_rules(ds) -> None:
    ob, dp = ds.objects, ds.datapoints
    scene: dict[str, set] = {}
    for p, o in zip(ob["participant_id"].tolist(), ob["object_id"].tolist()):
        assert o not in scene.setdefault(p, set())
        scene[p].add(o)
    assert set(scene) == set(dp["participant_id"].tolist())
    for k in range(len(ds.requests)):
        rows = ds.request_rows(k)
        p = rows["participant_id"][0]
        t = rows["t"]
        assert np.isfinite(t).all() and (np.diff(t) >= 0).all()
        assert len(set(rows["target_id"].tolist())) == 1 and rows["target_id"][0] in scene[p]
        assert all(g == "" or g in scene[p] for g in rows["wizard_guess_id"].tolist())
    for p in scene:
        ids = ds.requests.request_id[ds.requests.of_participant(p)].tolist()
        assert ids == list(range(len(ids)))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_corrupted_dataset_is_refused_or_read_exactly(data):
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "ds"
        shutil.copytree(HANDMADE, folder)
        target = data.draw(st.sampled_from(FILES), label="file")
        gz = target != "meta.json" and data.draw(st.booleans(), label="gzip")
        raw = (folder / target).read_bytes()
        if gz:
            (folder / target).unlink()
            packed = gzip.compress(raw, mtime=0)
            if data.draw(st.booleans(), label="corrupt the gzip bytes"):
                target, raw = target + ".gz", packed
            else:  # corrupt the text, then compress it
                (folder / (target + ".gz")).write_bytes(gzip.compress(_corrupt(raw, data.draw)))
                raw = None
        if raw is not None:
            (folder / target).write_bytes(_corrupt(raw, data.draw))

        try:
            ds = read_dataset(folder)
        except DatasetError as e:
            assert e.problems and all(isinstance(p, str) and ": " in p for p in e.problems)
            assert inspect_dataset(folder)[1] == e.problems
            event("refused")
            return
        event("accepted")
        _check_equal_to_files(folder, ds)
        _check_rules(ds)
