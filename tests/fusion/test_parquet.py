"""Parquet tables (the spec's "Parquet" section) and ``mrfetch convert``: exact round
trips, and problems named ``FILE:row N: COLUMN: message``."""
from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from demo.cli.convert import write_converted
from demo.cli.main import main
from fusion.data.reader import inspect_dataset
from fusion.data.writer import write_dataset
from tests.random_dataset import random_dataset


@pytest.fixture
def ds():
    return random_dataset(np.random.default_rng(8), participants=3, objects=5, requests=3, rows_per_request=9,
                          nan_rate=0.3, tricky_text=True)


def test_parquet_round_trip_is_exact(tmp_path, ds):
    write_converted(ds, tmp_path, "parquet")
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "calibration.parquet", "datapoints.parquet", "meta.json", "objects.csv"]
    back, problems = inspect_dataset(tmp_path)
    assert problems == []
    assert back.equals(ds)


def test_convert_command_there_and_back(tmp_path, ds, capsys):
    src = write_dataset(ds, tmp_path / "src")
    (src / "truth.json").write_text("{}\n")
    assert main(["convert", str(src), str(tmp_path / "pq"), "--to", "parquet"]) == 0
    assert (tmp_path / "pq" / "truth.json").read_text() == "{}\n"
    assert main(["convert", str(tmp_path / "pq"), str(tmp_path / "csv"), "--to", "csv"]) == 0
    for name in ("meta.json", "objects.csv", "datapoints.csv", "calibration.csv"):
        assert (tmp_path / "csv" / name).read_bytes() == (src / name).read_bytes(), name
    assert main(["convert", str(src), str(tmp_path / "pq"), "--to", "parquet"]) == 2  # never overwrites
    assert "exists" in capsys.readouterr().err


def _rewrite(folder, column, values):
    path = folder / "datapoints.parquet"
    table = pq.read_table(path)
    i = table.column_names.index(column)
    pq.write_table(table.set_column(i, column, values), path)


def _problems(folder):
    dataset, problems = inspect_dataset(folder)
    assert dataset is None
    return problems


def test_parquet_problems_name_file_row_and_column(tmp_path, ds):
    write_converted(ds, tmp_path, "parquet")
    n = len(ds.datapoints)
    flags = np.zeros(n, np.int64)
    flags[4] = 2
    _rewrite(tmp_path, "head_fixation", pa.array(flags))
    assert _problems(tmp_path) == ["datapoints.parquet:row 5: head_fixation: expected a boolean 0 or 1, found 2"]

    write_converted(ds, tmp_path / "b", "parquet")
    t = ds.datapoints["t"].copy()
    t[7] = np.nan
    t[2] = t[1] - 1.0
    _rewrite(tmp_path / "b", "t", pa.array(t))
    problems = _problems(tmp_path / "b")
    assert problems[0].startswith("datapoints.parquet:row 3: t: t decreases within request 0 of 'p00'")
    assert problems[1] == "datapoints.parquet:row 8: t: required value is empty"

    write_converted(ds, tmp_path / "c", "parquet")
    _rewrite(tmp_path / "c", "head_x", pa.array(ds.datapoints["head_x"].astype(np.float32)))
    assert _problems(tmp_path / "c") == ["datapoints.parquet:0: head_x: expected float64, found float"]


def test_one_storage_per_table(tmp_path, ds):
    write_dataset(ds, tmp_path)
    write_converted(ds, tmp_path / "pq", "parquet")
    (tmp_path / "pq" / "datapoints.parquet").rename(tmp_path / "datapoints.parquet")
    assert "both datapoints.csv and datapoints.parquet are present; keep only one" in _problems(tmp_path)[0]
    (tmp_path / "datapoints.csv").unlink()
    back, problems = inspect_dataset(tmp_path)
    assert problems == [] and back.equals(ds)


def test_parquet_infinity_is_refused_as_in_a_csv_file(tmp_path, ds):
    # the readers share one rule (fusion.data.columns.refused): inf is refused everywhere
    write_converted(ds, tmp_path, "parquet")
    x = ds.datapoints["head_x"].copy()
    x[3] = -np.inf
    _rewrite(tmp_path, "head_x", pa.array(x))
    assert _problems(tmp_path) == ["datapoints.parquet:row 4: head_x: must be a finite number, found -inf"]
    write_dataset(ds, tmp_path / "csv")
    path = tmp_path / "csv" / "datapoints.csv"
    lines = path.read_text().split("\n")
    header = lines[0].split(",")
    assert '"' not in lines[4]
    cells = lines[4].split(",")
    cells[header.index("head_x")] = "-inf"
    lines[4] = ",".join(cells)
    path.write_text("\n".join(lines))
    assert _problems(tmp_path / "csv") == ["datapoints.csv:5: head_x: must be a finite number, found '-inf'"]
