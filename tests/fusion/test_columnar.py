"""The reader's columnar fast path (pyarrow): it takes a plainly valid file and gives
exactly the careful parser's columns; anything unusual it declines, so the careful
parser's verdict and messages stand."""
from __future__ import annotations

import numpy as np
import pytest

from fusion.data import columnar
from fusion.data.reader import inspect_dataset
from fusion.data.writer import write_dataset
from tests.random_dataset import random_dataset



def _careful(monkeypatch, folder):
    return inspect_dataset(folder, fast=False)  # every file by the careful parser


@pytest.mark.parametrize("compress", [False, True])
@pytest.mark.parametrize("decimals", [None, 4])
def test_fast_path_takes_valid_files_and_equals_the_careful_parser(tmp_path, monkeypatch, compress, decimals):
    rng = np.random.default_rng(3)
    ds = random_dataset(rng, participants=3, objects=5, requests=3, rows_per_request=40, nan_rate=0.3,
                        tricky_text=False, decimals=decimals)
    folder = write_dataset(ds, tmp_path / "ds", compress=compress)
    suffix = ".csv.gz" if compress else ".csv"
    for name in ("objects", "datapoints", "calibration"):
        assert columnar.parse_fast(folder / f"{name}{suffix}", name) is not None, name
    fast, problems = inspect_dataset(folder)
    careful, careful_problems = _careful(monkeypatch, folder)
    assert problems == careful_problems == []
    assert fast.equals(careful) and fast.equals(ds)
    for table in ("objects", "datapoints", "calibration"):
        for col, values in getattr(fast, table).columns.items():
            assert values.dtype == getattr(careful, table)[col].dtype, (table, col)


def test_quoted_text_goes_the_careful_way_and_reads_the_same(tmp_path, monkeypatch):
    ds = random_dataset(np.random.default_rng(4), rows_per_request=30, tricky_text=True)
    folder = write_dataset(ds, tmp_path / "ds")
    assert b'"' in (folder / "datapoints.csv").read_bytes()
    assert columnar.parse_fast(folder / "datapoints.csv", "datapoints") is None
    assert inspect_dataset(folder)[0].equals(ds)


def _edit(folder, old: bytes, new: bytes, count: int = 1):
    path = folder / "datapoints.csv"
    data = path.read_bytes()
    assert old in data
    path.write_bytes(data.replace(old, new, count))


# Each edit makes a file the fast path must decline: the careful parser reports a
# problem (or, for the accepted oddities, reads a value only it may judge).
EDITS = {
    "space before a number": (b",0.5,", b", 0.5,"),
    "nan written out": (b",0.5,", b",nan,"),
    "inf written out": (b",0.5,", b",inf,"),
    "overflow to inf": (b",0.5,", b",1e400,"),
    "a hexadecimal integer": (b"\np00,0,", b"\np00,0x0,"),  # pyarrow's int64 would read 0
    "carriage returns": (b"\n", b"\r\n", -1),
    "a blank line": (b"\np00,1,", b"\n\np00,1,"),
    "a field too many": (b"\np00,1,", b"\np00,1,,"),
    "a bad boolean": (b",0,0.25,", b",2,0.25,"),
    "a NUL byte": (b",0.5,", b",0.\x005,"),
    "invalid UTF-8": (b",0.5,", b",0.5\xff,"),
    "a letter in a number": (b",0.5,", b",0.5x,"),
}


@pytest.mark.parametrize("edit", sorted(EDITS))
def test_fast_path_declines_and_the_careful_verdict_stands(tmp_path, monkeypatch, edit):
    rng = np.random.default_rng(5)
    ds = random_dataset(rng, participants=2, objects=4, requests=2, rows_per_request=30, nan_rate=0.0,
                        tricky_text=False, decimals=None)
    ds.datapoints.columns["head_x"][:] = 0.5
    ds.datapoints.columns["head_fixation"][:] = 0
    ds.datapoints.columns["left_tip_x"][:] = 0.25
    folder = write_dataset(ds, tmp_path / "ds")
    _edit(folder, *EDITS[edit])
    assert columnar.parse_fast(folder / "datapoints.csv", "datapoints") is None
    got, problems = inspect_dataset(folder)
    want, want_problems = _careful(monkeypatch, folder)
    assert problems == want_problems
    assert (got is None) == (want is None)
    if got is not None:
        assert got.equals(want)


def test_an_integer_is_converted_by_the_careful_rule_on_both_paths(tmp_path):
    # the fast path converts each distinct integer text by parse_cell: "+0" is 0 there too
    ds = random_dataset(np.random.default_rng(5), participants=2, objects=4, requests=2, rows_per_request=30,
                        tricky_text=False)
    folder = write_dataset(ds, tmp_path / "ds")
    _edit(folder, b"\np00,0,", b"\np00,+0,")
    assert columnar.parse_fast(folder / "datapoints.csv", "datapoints") is not None
    got, careful = inspect_dataset(folder)[0], inspect_dataset(folder, fast=False)[0]
    assert got.equals(careful) and got.equals(ds)


def test_missing_required_column_and_duplicate_column_are_declined(tmp_path, monkeypatch):
    ds = random_dataset(np.random.default_rng(6), tricky_text=False)
    folder = write_dataset(ds, tmp_path / "ds")
    path = folder / "datapoints.csv"
    head, rest = path.read_bytes().split(b"\n", 1)
    for bad_head in (head.replace(b"participant_id", b"who"), head.replace(b"head_y", b"head_x")):
        path.write_bytes(bad_head + b"\n" + rest)
        assert columnar.parse_fast(path, "datapoints") is None
        assert inspect_dataset(folder)[1] == _careful(monkeypatch, folder)[1] != []


def test_byte_order_mark_and_missing_final_line_break_are_taken(tmp_path, monkeypatch):
    ds = random_dataset(np.random.default_rng(7), tricky_text=False)
    folder = write_dataset(ds, tmp_path / "ds")
    path = folder / "datapoints.csv"
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes().rstrip(b"\n"))
    assert columnar.parse_fast(path, "datapoints") is not None
    assert inspect_dataset(folder)[0].equals(ds)


def test_a_line_near_the_csv_field_limit_is_declined(tmp_path, monkeypatch):
    import csv

    ds = random_dataset(np.random.default_rng(9), rows_per_request=20, tricky_text=False)
    folder = write_dataset(ds, tmp_path / "ds")
    limit = csv.field_size_limit()
    try:
        csv.field_size_limit(64)
        _edit(folder, b"the", b"the" + b"e" * 100)  # a long word in a speech_text: a long field
        assert columnar.parse_fast(folder / "datapoints.csv", "datapoints") is None
        assert inspect_dataset(folder)[1] == _careful(monkeypatch, folder)[1] != []
    finally:
        csv.field_size_limit(limit)
