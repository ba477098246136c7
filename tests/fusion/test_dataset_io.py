"""Reader and writer: exact round trips, determinism, RFC 4180 text, the hand-written dataset."""
from __future__ import annotations

import csv
import gzip
import io
import math
from pathlib import Path

import numpy as np
import pytest

from fusion.data.dataset import Dataset, Table
from fusion.data.reader import read_dataset
from fusion.data.schema import COLUMNS, MISSING_BOOL, SCHEMA
from fusion.data.writer import write_dataset
from tests.random_dataset import random_dataset

HANDMADE = Path(__file__).parents[1] / "data" / "handmade"


def _csv_rows(path):
    data = path.read_bytes()
    if path.name.endswith(".gz"):
        data = gzip.decompress(data)
    return list(csv.reader(io.StringIO(data.decode("utf-8"), newline="")))


@pytest.mark.parametrize("compress", [False, True, {"datapoints"}, {"objects", "calibration"}])
def test_round_trip_exact(tmp_path, rng, compress):
    ds = random_dataset(rng, participants=3, objects=5, requests=3, rows_per_request=7, nan_rate=0.3)
    out = write_dataset(ds, tmp_path / "ds", compress=compress)
    back = read_dataset(out)
    assert back.equals(ds)
    assert np.array_equal(back.requests.offsets, ds.requests.offsets)
    names = {p.name for p in out.iterdir()}
    packed = {"objects", "datapoints", "calibration"} if compress is True else (compress or set())
    for name in ("objects", "datapoints", "calibration"):
        assert (f"{name}.csv.gz" in names) == (name in packed)
        assert (f"{name}.csv" in names) == (name not in packed)


def test_writing_is_deterministic(tmp_path, rng):
    ds = random_dataset(rng)
    a = write_dataset(ds, tmp_path / "a", compress=True)
    b = write_dataset(read_dataset(a), tmp_path / "b", compress=True)
    for name in ("meta.json", "objects.csv.gz", "datapoints.csv.gz", "calibration.csv.gz"):
        assert (a / name).read_bytes() == (b / name).read_bytes()
    raw = (a / "datapoints.csv.gz").read_bytes()
    assert raw[:4] == b"\x1f\x8b\x08\x00"  # no FNAME flag: no file name stored
    assert raw[4:8] == b"\x00\x00\x00\x00"  # mtime 0


def test_rewrite_replaces_stale_siblings(tmp_path, rng):
    ds = random_dataset(rng)
    out = write_dataset(ds, tmp_path / "ds", compress=True)
    no_cal = Dataset(ds.meta, ds.objects, ds.datapoints, None)
    write_dataset(no_cal, out)
    assert sorted(p.name for p in out.iterdir()) == ["datapoints.csv", "meta.json", "objects.csv"]
    assert read_dataset(out).equals(no_cal)


def test_compress_names_checked(tmp_path, rng):
    with pytest.raises(ValueError, match="unknown files"):
        write_dataset(random_dataset(rng), tmp_path, compress={"datapoint"})


def test_writer_refuses_other_schema(tmp_path, rng):
    ds = random_dataset(rng)
    ds.meta["schema"] = "other/1"
    with pytest.raises(ValueError, match="other/1"):
        write_dataset(ds, tmp_path)


def _one_object_dataset(x_values, names=None) -> Dataset:
    n = len(x_values)
    names = names or [f"o{i}" for i in range(n)]
    objects = Table({
        "participant_id": np.array(["p"] * n, dtype=object), "object_id": np.array(names, dtype=object),
        "x": np.array(x_values, dtype=float), "y": np.zeros(n), "z": np.zeros(n),
        "colour": np.array(["red"] * n, dtype=object), "shape": np.array(["cube"] * n, dtype=object),
        "size": np.array(["small"] * n, dtype=object), "yaw": np.full(n, np.nan),
    })
    one = {c: np.zeros(1, {"str": object, "float": float, "int": np.int64, "bool": np.int8}[k])
           for c, k, _ in COLUMNS["datapoints"]}
    one["participant_id"][0], one["target_id"][0], one["speech_text"][0], one["wizard_guess_id"][0] = "p", names[0], "", ""
    return Dataset({"schema": SCHEMA}, objects, Table(one))


def test_float_text_is_shortest_round_trip(tmp_path):
    xs = [0.1, -0.0, 1e-300, 5e-324, 1.7976931348623157e308, 1 / 3, 2.5e16, -123.456, 0.0]
    out = write_dataset(_one_object_dataset(xs), tmp_path / "ds")
    rows = _csv_rows(out / "objects.csv")
    x_text = [r[rows[0].index("x")] for r in rows[1:]]
    assert x_text == [repr(x) for x in xs]
    back = read_dataset(out).objects["x"]
    assert back.tobytes() == np.array(xs).tobytes()  # bit-identical, the sign of -0.0 included
    assert [r[rows[0].index("yaw")] for r in rows[1:]] == [""] * len(xs)  # NaN is an empty field


def test_bools_and_missing_bools(tmp_path, rng):
    ds = random_dataset(rng, nan_rate=0.5)
    out = write_dataset(ds, tmp_path / "ds")
    rows = _csv_rows(out / "datapoints.csv")
    j = rows[0].index("left_pointing")
    expected = {0: "0", 1: "1", MISSING_BOOL: ""}
    assert [r[j] for r in rows[1:]] == [expected[v] for v in ds.datapoints["left_pointing"].tolist()]
    assert set(ds.datapoints["left_pointing"].tolist()) == {0, 1, MISSING_BOOL}


@pytest.mark.parametrize("name", ['say "hi"', "a,b", "two\nlines", "cr\r\nlf", "\r", "  padded  ", "é ü 漢字", ","])
def test_any_text_survives(tmp_path, name):
    out = write_dataset(_one_object_dataset([1.0, 2.0], [name, "plain"]), tmp_path / "ds")
    assert _csv_rows(out / "objects.csv")[1][1] == name  # independent RFC 4180 parse agrees
    assert read_dataset(out).objects["object_id"].tolist() == [name, "plain"]


def test_column_order_free_and_extra_columns_ignored(tmp_path, rng):
    ds = random_dataset(rng)
    out = write_dataset(ds, tmp_path / "ds")
    rows = _csv_rows(out / "datapoints.csv")
    order = list(reversed(range(len(rows[0]))))
    with open(out / "datapoints.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\r\n")  # CRLF line ends, as RFC 4180 writes them
        for k, r in enumerate(rows):
            w.writerow([r[i] for i in order] + (["extra"] if k == 0 else [str(k)]))
    assert read_dataset(out).equals(ds)


def test_handmade_values():
    ds = read_dataset(HANDMADE)
    assert ds.meta["author_note"] == "other keys are free"
    assert ds.participants == ["alice", "bob"]
    assert ds.requests.lengths.tolist() == [4, 3, 4, 3]
    ob = ds.objects
    assert set(ob.columns) == {c for c, _, _ in COLUMNS["objects"]}  # the extra "note" column is not kept
    assert ob["object_id"].tolist() == ["a1", "a2", "a3", "b1", "b2", "b3", "b4"]
    assert ob["yaw"][1] == 1.5708 and math.isnan(ob["yaw"][2])
    assert ob["x"][0] == 0.10 and ob["z"][2] == 0.02
    assert ob["colour"][6] == "red" and ob["shape"][6] == "cylinder"
    dp = ds.datapoints
    assert dp["t"].tolist()[:4] == [0.0, 0.8, 1.6, 2.4]
    assert dp["speech_text"][3] == "the red brick on the left"
    assert dp["speech_text"][0] == ""
    assert dp["head_fixation"][3] == MISSING_BOOL
    assert dp["right_pointing"][13] == MISSING_BOOL
    assert dp["right_dir_y"][1] == 0.36 and math.isnan(dp["left_tip_x"][1])
    assert dp["wizard_guess_id"][2] == "a2" and dp["wizard_guess_id"][1] == ""
    assert dp["request_id"].dtype == np.int64 and dp["request_id"].tolist()[4:8] == [1, 1, 1, 0]
    cal = ds.calibration
    assert cal["modality"].tolist() == ["head", "head", "left", "right"]
    assert cal["point_y"][3] == -0.2 and cal["right_dir_z"][3] == -0.48
    assert ds.calibration_of("bob")["point_id"].tolist() == ["c2"]


def test_handmade_rewrite_round_trips(tmp_path):
    ds = read_dataset(HANDMADE)
    out = write_dataset(ds, tmp_path / "copy", compress={"datapoints"})
    assert read_dataset(out).equals(ds)
