"""Every bad-input case of docs/dataset.md: the problem names file, line and column.

Each case edits a copy of the hand-written dataset (tests/data/handmade) whose
line layout is known: datapoints.csv has alice's request 0 on lines 2-5, her
request 1 on 6-8, bob's request 0 on 9-12 and request 1 on 13-15; objects.csv
has a1..a3 on lines 2-4, b1 on 5, b2 on 6-7 (a quoted two-line note), b3 on 8,
b4 on 9; calibration.csv rows are lines 2-5; meta.json has "schema" on line 2.
"""
from __future__ import annotations

import gzip
import shutil
from pathlib import Path

import pytest

from demo.cli import main as cli_main
from fusion.data.parsed import MAX_PROBLEMS_PER_FILE
from fusion.data.reader import inspect_dataset, read_dataset
from fusion.data.schema import DatasetError

HANDMADE = Path(__file__).parents[1] / "data" / "handmade"


@pytest.fixture
def ds(tmp_path) -> Path:
    folder = tmp_path / "ds"
    shutil.copytree(HANDMADE, folder)
    return folder


def edit(folder: Path, name: str, old: str, new: str, count: int = 1) -> None:
    path = folder / name
    text = path.read_text(encoding="utf-8")
    assert text.count(old) >= count, f"{old!r} not in {name}"
    path.write_text(text.replace(old, new, count), encoding="utf-8")


def problems(folder: Path) -> list[str]:
    dataset, found = inspect_dataset(folder)
    assert dataset is None and found, "expected the dataset to be refused"
    with pytest.raises(DatasetError) as info:
        read_dataset(folder)
    assert info.value.problems == found
    return found


def assert_problem(folder: Path, where: str, text: str = "") -> list[str]:
    """Some problem starts with ``where`` ("FILE:LINE: COLUMN:") and contains ``text``."""
    found = problems(folder)
    hits = [p for p in found if p.startswith(where + " ") and text in p]
    assert hits, f"no problem {where!r} containing {text!r} in:\n" + "\n".join(found)
    return found


def test_handmade_is_valid():
    dataset, found = inspect_dataset(HANDMADE)
    assert found == [] and dataset is not None


# --------------------------------------------------------------------------- files

@pytest.mark.parametrize("name, where", [
    ("meta.json", "meta.json:0: -:"),
    ("objects.csv", "objects.csv:0: -:"),
    ("datapoints.csv", "datapoints.csv:0: -:"),
])
def test_missing_required_file(ds, name, where):
    (ds / name).unlink()
    assert_problem(ds, where, "required file missing")


def test_calibration_is_optional(ds):
    (ds / "calibration.csv").unlink()
    dataset = read_dataset(ds)
    assert dataset.calibration is None


def test_both_plain_and_gzip(ds):
    (ds / "datapoints.csv.gz").write_bytes(gzip.compress((ds / "datapoints.csv").read_bytes()))
    assert_problem(ds, "datapoints.csv:0: -:", "both")


def test_folder_missing(tmp_path):
    found = problems(tmp_path / "nope")
    assert "not a dataset folder" in found[0]


def test_directory_instead_of_file(ds):
    (ds / "objects.csv").unlink()
    (ds / "objects.csv").mkdir()
    assert_problem(ds, "objects.csv:0: -:", "not a regular file")


@pytest.mark.parametrize("payload, text", [
    (b"", "empty file"),
    (b"\x00\xff\xfe\x89PNG\r\n\x1a\n\x00\x00", "not valid UTF-8"),
])
def test_empty_or_binary_file(ds, payload, text):
    (ds / "objects.csv").write_bytes(payload)
    assert_problem(ds, "objects.csv:1: -:", text)


def test_undecodable_utf8_names_its_line(ds):
    edit(ds, "datapoints.csv", "bob,0,0.5,", "bob,0,0.5,")
    path = ds / "datapoints.csv"
    path.write_bytes(path.read_bytes().replace(b"the green,b2", b"the gr\xe9en,b2"))
    assert_problem(ds, "datapoints.csv:10: -:", "not valid UTF-8")


@pytest.mark.parametrize("damage", ["truncate", "garbage"])
def test_bad_gzip(ds, damage):
    raw = gzip.compress((ds / "datapoints.csv").read_bytes())
    (ds / "datapoints.csv").unlink()
    (ds / "datapoints.csv.gz").write_bytes(raw[: len(raw) // 2] if damage == "truncate" else b"not gzip at all")
    assert_problem(ds, "datapoints.csv.gz:0: -:", "gzip")


def test_gzip_file_reads_like_plain(ds):
    plain = read_dataset(ds)
    raw = (ds / "objects.csv").read_bytes()
    (ds / "objects.csv").unlink()
    (ds / "objects.csv.gz").write_bytes(gzip.compress(raw))
    assert read_dataset(ds).equals(plain)


# --------------------------------------------------------------------------- meta.json

def test_unknown_schema(ds):
    edit(ds, "meta.json", '"mrfetch-dataset/1"', '"mrfetch-dataset/2"')
    assert_problem(ds, "meta.json:2: schema:", "unknown schema 'mrfetch-dataset/2'")


def test_schema_key_missing(ds):
    edit(ds, "meta.json", '"schema"', '"schemas"')
    assert_problem(ds, "meta.json:1: schema:", "required key missing")


def test_malformed_meta(ds):
    edit(ds, "meta.json", '"sampling": "event",', '"sampling": "event"')
    assert_problem(ds, "meta.json:5: -:", "not valid JSON")


def test_meta_not_an_object(ds):
    (ds / "meta.json").write_text("[1, 2]\n")
    assert_problem(ds, "meta.json:1: -:", "JSON object")


@pytest.mark.parametrize("value", ['"hourly"', "0", "-60", "true", "null", "NaN"])
def test_bad_sampling(ds, value):
    edit(ds, "meta.json", '"sampling": "event"', f'"sampling": {value}')
    assert_problem(ds, "meta.json:4: sampling:", "positive number")


def test_numeric_sampling_is_fine(ds):
    edit(ds, "meta.json", '"sampling": "event"', '"sampling": 60')
    assert read_dataset(ds).meta["sampling"] == 60


# --------------------------------------------------------------------------- header and rows

@pytest.mark.parametrize("file, column", [
    ("datapoints.csv", "t"), ("datapoints.csv", "speech_text"), ("datapoints.csv", "right_pointing"),
    ("objects.csv", "colour"), ("calibration.csv", "modality"),
])
def test_missing_required_column(ds, file, column):
    edit(ds, file, f",{column},", f",{column}_renamed,")
    assert_problem(ds, f"{file}:1: {column}:", "required column missing")


def test_optional_column_may_be_absent(ds):
    edit(ds, "objects.csv", ",yaw,", ",yaw_deg,")
    dataset = read_dataset(ds)
    assert "yaw" in dataset.objects and all(v != v for v in dataset.objects["yaw"])


def test_duplicate_header_column(ds):
    edit(ds, "objects.csv", ",note\n", ",x\n")
    assert_problem(ds, "objects.csv:1: x:", "appears twice")


def test_ragged_row(ds):
    edit(ds, "datapoints.csv", "bob,0,1.5,-0.62,", "bob,0,1.5,-0.62,,")
    assert_problem(ds, "datapoints.csv:11: -:", "29 fields, the header has 28")


def test_blank_line(ds):
    edit(ds, "datapoints.csv", "\nbob,0,0.0,", "\n\nbob,0,0.0,")
    assert_problem(ds, "datapoints.csv:9: -:", "blank line")


def test_malformed_quoting(ds):
    edit(ds, "datapoints.csv", ",the green,b2,", ',"the" green,b2,')
    assert_problem(ds, "datapoints.csv:10: -:", "malformed CSV")


def test_line_numbers_count_quoted_newlines(ds):
    edit(ds, "objects.csv", "b3,bob,yellow,brick,large,-0.1,", "b3,bob,yellow,brick,large,west,")
    assert_problem(ds, "objects.csv:8: x:", "expected a number, found 'west'")


# --------------------------------------------------------------------------- value types

@pytest.mark.parametrize("file, old, new, where, text", [
    ("objects.csv", "a2,alice,red,brick,small,0.12,", "a2,alice,red,brick,small,0.1 2,", "objects.csv:3: x:",
     "expected a number"),
    ("objects.csv", "0.015,1.5708,", "0.015,1_5708,", "objects.csv:3: yaw:", "expected a number"),
    ("datapoints.csv", "alice,1,1.2,-0.6,0.02,", "alice,1,1.2,-0.6,０.02,", "datapoints.csv:7: head_y:",
     "expected a number"),
    ("datapoints.csv", "bob,1,0.9,", "bob,1.0,0.9,", "datapoints.csv:14: request_id:", "expected an integer"),
    ("datapoints.csv", "bob,1,0.9,", "bob,one,0.9,", "datapoints.csv:14: request_id:", "expected an integer"),
    ("datapoints.csv", "bob,1,0.9,", "bob,99999999999999999999,0.9,", "datapoints.csv:14: request_id:",
     "out of range"),
    ("datapoints.csv", "-0.1,1,-0.35", "-0.1,true,-0.35", "datapoints.csv:7: head_fixation:", "0 or 1"),
    ("datapoints.csv", ",0,0,,a1,\n", ",0,2,,a1,\n", "datapoints.csv:2: speaking:", "0 or 1"),
    ("calibration.csv", "bob,right,", "bob,eyes,", "calibration.csv:5: modality:", "head, left, right"),
    ("calibration.csv", "alice,left,c1,0.1,", "alice,left,c1,x,", "calibration.csv:4: point_x:", "number"),
])
def test_wrong_type(ds, file, old, new, where, text):
    edit(ds, file, old, new)
    assert_problem(ds, where, text)


@pytest.mark.parametrize("file, old, new, where", [
    ("datapoints.csv", "bob,0,0.5,", ",0,0.5,", "datapoints.csv:10: participant_id:"),
    ("datapoints.csv", "bob,0,0.5,", "bob,,0.5,", "datapoints.csv:10: request_id:"),
    ("datapoints.csv", "bob,0,0.5,", "bob,0,,", "datapoints.csv:10: t:"),
    ("datapoints.csv", "the green,b2,", "the green,,", "datapoints.csv:10: target_id:"),
    ("objects.csv", "b1,bob,", ",bob,", "objects.csv:5: object_id:"),
    ("objects.csv", "b1,bob,green", "b1,bob,", "objects.csv:5: colour:"),
    ("objects.csv", "cube,small,0.0,0.1,", "cube,small,,0.1,", "objects.csv:5: x:"),
    ("calibration.csv", "bob,right,c2,", "bob,right,,", "calibration.csv:5: point_id:"),
])
def test_required_value_empty(ds, file, old, new, where):
    edit(ds, file, old, new)
    assert_problem(ds, where, "required value is empty")


def test_empty_sensor_values_are_tracking_loss(ds):
    dataset = read_dataset(ds)
    row = dataset.datapoints.row(0)
    assert row["left_tip_x"] != row["left_tip_x"]  # NaN: not tracked


# --------------------------------------------------------------------------- cross-row rules

@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e999"])
def test_non_finite_t(ds, value):
    edit(ds, "datapoints.csv", "bob,0,1.5,", f"bob,0,{value},")
    assert_problem(ds, "datapoints.csv:11: t:", "finite")


def test_decreasing_t(ds):
    edit(ds, "datapoints.csv", "bob,0,1.5,", "bob,0,0.4,")
    assert_problem(ds, "datapoints.csv:11: t:", "decreases")


def test_equal_t_is_fine(ds):
    dataset, found = inspect_dataset(ds)
    assert found == [] and dataset is not None
    # alice's request 1 has two rows at t = 1.2: both are read, in file order.
    (k,) = [k for k in dataset.requests.of_participant("alice") if dataset.requests.request_id[k] == 1]
    rows = dataset.request_rows(int(k))
    same = rows["t"] == 1.2
    assert same.sum() == 2 and list(rows["speech_text"][same]) == ["blue", "blue cylinder"]
    assert read_dataset(ds).datapoints.equals(dataset.datapoints)


def test_target_not_in_scene(ds):
    edit(ds, "datapoints.csv", ",b4,\n", ",a1,\n")  # a1 is alice's, not bob's
    assert_problem(ds, "datapoints.csv:13: target_id:", "'a1' is not an object of participant 'bob'")


def test_wizard_guess_not_in_scene(ds):
    edit(ds, "datapoints.csv", "green cube,b2,b1", "green cube,b2,zz")
    assert_problem(ds, "datapoints.csv:11: wizard_guess_id:", "'zz' is not an object")


def test_target_changes_within_request(ds):
    edit(ds, "datapoints.csv", "the green cube,b2,b1", "the green cube,b3,b1")
    assert_problem(ds, "datapoints.csv:11: target_id:", "changes within request 0")


def test_duplicate_object_id(ds):
    edit(ds, "objects.csv", "b3,bob,", "b1,bob,")
    assert_problem(ds, "objects.csv:8: object_id:", "duplicate object_id 'b1'")


def test_same_object_id_in_two_scenes_is_fine(ds):
    edit(ds, "objects.csv", "b1,bob,", "a1,bob,")
    edit(ds, "datapoints.csv", "the green cube,b2,b1", "the green cube,b2,a1")
    assert read_dataset(ds).objects["object_id"][3] == "a1"


def test_request_with_no_rows(ds):
    for line in ("bob,1,0.0,", "bob,1,0.9,", "bob,1,1.8,"):
        edit(ds, "datapoints.csv", line, line.replace("bob,1,", "bob,2,"))
    assert_problem(ds, "datapoints.csv:13: request_id:", "request 1 of 'bob' has no rows")


def test_request_rows_not_contiguous(ds):
    # alice's request 1 rows, then one more row of her request 0
    edit(ds, "datapoints.csv", "alice,1,1.2,-0.6,0.02,0.45,0.0,0.6,-0.1,1,-0.35,0.15,0.12,0.8,-0.48,-0.36,1,,,,,,,0,1,blue cylinder",
         "alice,0,3.0,-0.6,0.02,0.45,0.0,0.6,-0.1,1,-0.35,0.15,0.12,0.8,-0.48,-0.36,1,,,,,,,0,1,blue cylinder")
    edit(ds, "datapoints.csv", "blue cylinder,a3,a3", "blue cylinder,a1,a3")
    assert_problem(ds, "datapoints.csv:8: request_id:", "not contiguous")


def test_requests_out_of_order(ds):
    text = (ds / "datapoints.csv").read_text().splitlines(keepends=True)
    # swap bob's two requests: request 1 (lines 13-15) before request 0 (lines 9-12)
    (ds / "datapoints.csv").write_text("".join(text[:8] + text[12:15] + text[8:12]))
    assert_problem(ds, "datapoints.csv:12: request_id:", "out of order")


def test_participant_rows_not_contiguous(ds):
    text = (ds / "datapoints.csv").read_text().splitlines(keepends=True)
    # alice r0, bob r0, alice r1, bob r1
    (ds / "datapoints.csv").write_text("".join(text[:5] + text[8:12] + text[5:8] + text[12:15]))
    assert_problem(ds, "datapoints.csv:10: participant_id:", "not contiguous")


def test_participant_without_scene(ds):
    edit(ds, "datapoints.csv", "\nbob,", "\ncarol,", count=7)
    found = assert_problem(ds, "datapoints.csv:9: participant_id:", "'carol' has no scene")
    assert not any("target_id" in p for p in found)  # no cascade for a participant without a scene
    assert any(p.startswith("objects.csv:5: participant_id:") and "'bob' has a scene but no requests" in p
               for p in found)


def test_calibration_t_decreasing(ds):
    edit(ds, "calibration.csv", "c1,0.1,0.0,1.4,", "c1,0.1,0.0,0.1,")
    assert_problem(ds, "calibration.csv:3: t:", "decreases")


def test_colour_not_a_lowercase_word(ds):
    edit(ds, "objects.csv", "a1,alice,red,", "a1,alice,Red,")
    assert_problem(ds, "objects.csv:2: colour:", "lowercase word")


# --------------------------------------------------------------------------- reporting

def test_all_problems_reported_sorted_and_capped(ds):
    lines = (ds / "datapoints.csv").read_text().splitlines(keepends=True)
    bad_row = lines[1].replace("alice,0,0.0,-0.6,", "alice,0,0.0,oops,")
    (ds / "datapoints.csv").write_text("".join(lines[:1] + [bad_row] * 60 + lines[2:]))
    edit(ds, "objects.csv", "a1,alice,red,brick,small,0.10,", "a1,alice,red,brick,small,ten,")
    found = problems(ds)
    dp = [p for p in found if p.startswith("datapoints.csv:")]
    assert len(dp) == MAX_PROBLEMS_PER_FILE + 1
    assert dp[0].startswith("datapoints.csv:2: head_x: expected a number, found 'oops'")
    assert dp[MAX_PROBLEMS_PER_FILE - 1].startswith(f"datapoints.csv:{MAX_PROBLEMS_PER_FILE + 1}: head_x:")
    assert dp[-1] == "datapoints.csv:0: -: ... 10 more problems in this file"
    assert "objects.csv:2: x: expected a number, found 'ten'" in found


def test_problem_line_format(ds):
    edit(ds, "datapoints.csv", "bob,0,1.5,", "bob,0,0.4,")
    edit(ds, "objects.csv", "b3,bob,", "b1,bob,")
    import re

    for p in problems(ds):
        assert re.fullmatch(r"[^:]+:\d+: [a-z_-]+: .+", p), p


def test_cli_valid(capsys):
    assert cli_main(["validate", str(HANDMADE)]) == 0
    out = capsys.readouterr().out
    assert "participants: 2" in out and "requests: 4" in out and "datapoints: 14" in out
    # durations of the four requests: 2.4, 1.2, 3.0, 1.8 s
    assert "mean 2.10 s, median 2.10 s" in out
    assert "objects per scene: mean 3.5, min 3, max 4" in out


def test_cli_invalid(ds, capsys):
    edit(ds, "datapoints.csv", "bob,0,1.5,", "bob,0,0.4,")
    assert cli_main(["validate", str(ds)]) == 2
    err = capsys.readouterr().err
    assert err.splitlines()[0].startswith("datapoints.csv:11: t: ")
