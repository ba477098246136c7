"""Bad input the fuzzing pointed at, each refused with file, line and column, never
a traceback: inf in a sensor column, a NUL byte, a row error inside a .csv.gz, a
cell of several megabytes, a quoted lone CR before a bad row.  Copies of the
hand-written dataset (layout in tests/fusion/test_validate.py's docstring)."""
from __future__ import annotations

import gzip
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from demo.cli import main as cli_main
from fusion.data.reader import inspect_dataset, read_dataset
from fusion.data.schema import DatasetError

ROOT = Path(__file__).resolve().parents[2]
HANDMADE = ROOT / "tests" / "data" / "handmade"
MB = 1 << 20


@pytest.fixture
def ds(tmp_path) -> Path:
    folder = tmp_path / "ds"
    shutil.copytree(HANDMADE, folder)
    return folder


def edit(folder: Path, name: str, old: str, new: str) -> None:
    path = folder / name
    text = path.read_text(encoding="utf-8")
    assert old in text, f"{old!r} not in {name}"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")


def refused(folder: Path, capsys) -> list[str]:
    dataset, problems = inspect_dataset(folder)
    assert dataset is None and problems
    with pytest.raises(DatasetError) as info:
        read_dataset(folder)
    assert info.value.problems == problems
    assert cli_main(["validate", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err.splitlines() == problems + [f"{folder}: not a valid mrfetch-dataset/1 dataset"]
    return problems


@pytest.mark.parametrize("value", ["inf", "-inf", "Infinity", "1e999", "-1e400"])
def test_inf_in_a_sensor_column(ds, value, capsys):
    edit(ds, "datapoints.csv", "bob,0,0.5,-0.62,", f"bob,0,0.5,{value},")
    assert refused(ds, capsys) == [f"datapoints.csv:10: head_x: must be a finite number, found {value!r}"]


def test_nan_text_is_missing_where_empty_is_allowed_and_refused_where_not(ds, capsys):
    edit(ds, "datapoints.csv", "bob,0,0.5,-0.62,", "bob,0,0.5,NaN,")
    assert read_dataset(ds).datapoints["head_x"][8] != read_dataset(ds).datapoints["head_x"][8]
    edit(ds, "objects.csv", "b1,bob,green,cube,small,0.0,", "b1,bob,green,cube,small,nan,")
    assert refused(ds, capsys) == ["objects.csv:5: x: must be a finite number, found 'nan'"]


@pytest.mark.parametrize("where, new, problem", [
    ("the green,b2,", "the gr\x00een,b2,", "datapoints.csv:10: speech_text: a NUL byte in field 26 ('the gr\\x00een')"),
    ("bob,0,0.5,-0.62,", "bob,0,0.5,-0.6\x002,", "datapoints.csv:10: head_x: a NUL byte in field 4 ('-0.6\\x002')"),
    ("bob,0,0.5,", "b\x00ob,0,0.5,", "datapoints.csv:10: participant_id: a NUL byte in field 1 ('b\\x00ob')"),
    (",speech_text,", ",speech\x00text,", "datapoints.csv:1: -: a NUL byte in header field 26 ('speech\\x00text')"),
])
def test_a_nul_byte(ds, where, new, problem, capsys):
    edit(ds, "datapoints.csv", where, new)
    found = refused(ds, capsys)
    assert any(p.startswith(problem) for p in found), found
    if "header" not in problem:
        assert len(found) == 1  # reported once, not again as each consequence of the value


def test_a_nul_byte_in_an_extra_column(ds, capsys):
    edit(ds, "objects.csv", "left of the cup", "left of\x00the cup")
    assert refused(ds, capsys) == ["objects.csv:2: -: a NUL byte in field 10 ('left of\\x00the cup'); a CSV file "
                                   "holds text: is it damaged or binary?"]


@pytest.mark.parametrize("old, new, problem", [
    ("bob,0,1.5,", "bob,0,0.4,", "datapoints.csv.gz:11: t: t decreases within request 0 of 'bob'"),
    ("bob,0,0.5,-0.62,", "bob,0,0.5,west,", "datapoints.csv.gz:10: head_x: expected a number, found 'west'"),
    ("bob,0,0.5,-0.62,", "bob,0,0.5,-0.62,,", "datapoints.csv.gz:10: -: row has 29 fields, the header has 28"),
])
def test_a_row_error_inside_a_gzip_file(ds, old, new, problem, capsys):
    edit(ds, "datapoints.csv", old, new)
    raw = (ds / "datapoints.csv").read_bytes()
    (ds / "datapoints.csv").unlink()
    (ds / "datapoints.csv.gz").write_bytes(gzip.compress(raw))
    found = refused(ds, capsys)
    assert found[0].startswith(problem), found


@pytest.mark.parametrize("where, cell, problem", [
    ("the green,b2,", lambda big: f"the green{big},b2,", "datapoints.csv:10: speech_text: field 26 is longer than"),
    ("the green,b2,", lambda big: f'"the ""green"", {big}",b2,', "datapoints.csv:10: speech_text: field 26 is longer"),
    ("the green,b2,", lambda big: f'"the\ngreen\n{big}",b2,', "datapoints.csv:10: speech_text: field 26 is longer"),
    ("bob,0,0.5,-0.62,", lambda big: f"bob,0,0.5,-0.62{big},", "datapoints.csv:10: head_x: field 4 is longer than"),
])
def test_a_cell_of_several_megabytes(ds, where, cell, problem, capsys):
    edit(ds, "datapoints.csv", where, cell("x" * (3 * MB)))
    found = refused(ds, capsys)
    assert len(found) == 1 and found[0].startswith(problem), found[0][:200]
    assert len(found[0]) < 300  # the message does not quote the cell


def test_a_cell_of_several_megabytes_in_the_header_and_after_a_quoted_newline(ds, capsys):
    edit(ds, "objects.csv", ",note\n", "," + "n" * (2 * MB) + "\n")
    assert refused(ds, capsys)[0].startswith("objects.csv:1: -: field 10 is longer than")
    shutil.copy(HANDMADE / "objects.csv", ds / "objects.csv")
    edit(ds, "objects.csv", "b3,bob,yellow,brick,large,-0.1,", "b3,bob,yellow,brick,large," + "9" * (2 * MB) + ",")
    assert refused(ds, capsys)[0].startswith("objects.csv:8: x: field 6 is longer than")  # after b2's two-line note


def test_line_numbers_after_a_quoted_lone_cr(ds, capsys):
    path = ds / "datapoints.csv"
    path.write_bytes(path.read_bytes().replace(b",the green,b2,", b',"the\rgreen",b2,', 1)
                     .replace(b"bob,0,1.5,", b"bob,0,0.4,", 1))
    assert refused(ds, capsys)[0].startswith("datapoints.csv:12: t: t decreases")  # row 11 moved down by the CR


def test_the_command_prints_problems_not_a_traceback(ds):
    edit(ds, "datapoints.csv", "the green,b2,", "the gr\x00een" + "x" * (4 * MB) + ",b2,")
    edit(ds, "datapoints.csv", "bob,0,1.5,-0.62,", "bob,0,1.5,inf,")
    raw = (ds / "datapoints.csv").read_bytes()
    (ds / "datapoints.csv").unlink()
    (ds / "datapoints.csv.gz").write_bytes(gzip.compress(raw))
    out = subprocess.run([sys.executable, "-m", "demo.cli", "validate", str(ds)], cwd=ROOT, capture_output=True,
                         text=True, timeout=120, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr[-2000:]
    lines = out.stderr.splitlines()
    assert lines[0].startswith("datapoints.csv.gz:10: speech_text: field 26 is longer than")
    assert lines[-1] == f"{ds}: not a valid mrfetch-dataset/1 dataset"
