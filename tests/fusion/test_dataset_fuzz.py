"""Randomly corrupted datasets: the reader raises DatasetError whose every problem
is a ``FILE:LINE: COLUMN: message`` line pointing into the folder, or returns
exactly what the files say (checked against an independent csv-module parse and
the spec's value syntax written out here, stricter than Python's int()/float(),
which take ``1_0``, ``" 1"`` and full-width digits), and the rules it accepted
hold (checked independently in plain Python).  Examples per run: the hypothesis
profile's (tests/conftest.py; 500 in CI, derandomized)."""
from __future__ import annotations

import csv
import gzip
import io
import json
import math
import re
import shutil
import tempfile
import zlib
from pathlib import Path

import numpy as np
from hypothesis import event, example, given
from hypothesis import strategies as st

from fusion.data.reader import inspect_dataset, read_dataset
from fusion.data.schema import COLUMNS, MISSING_BOOL, DatasetError

HANDMADE = Path(__file__).parents[1] / "data" / "handmade"
FILES = ["meta.json", "objects.csv", "datapoints.csv", "calibration.csv"]
JUNK = st.sampled_from(["", "x", "nan", "1e999", "-", "1.5", "2", "0", "a1", "b2", '"', ",", "\n", "é", " 1",
                        "1_0", "\x00", "inf", "99999999999999999999", "alice", "bob", "event", "\uff11", "\u0661",
                        "1.", ".5", "+1", "1e5", "-0", "NaN", "\r", "\ufeff", "1e", "9" * 400])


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


def _independent_parse(path: Path) -> tuple[str, list[list[str]]]:
    data = path.read_bytes()
    if path.name.endswith(".gz"):
        data = gzip.decompress(data)
    text = data.decode("utf-8-sig")
    return text, list(csv.reader(io.StringIO(text, newline=""), strict=True))


# --- the spec's value syntax (docs/dataset.md "Types"), written out independently of the reader

_DIGITS = frozenset("0123456789")  # ASCII only: str.isdigit() also takes full-width and other digits
# Columns whose value must not be empty (docs/dataset.md); the other floats may be empty or "nan".
_NOT_EMPTY = {
    "objects": {"participant_id", "object_id", "x", "y", "z", "colour", "shape", "size"},
    "datapoints": {"participant_id", "request_id", "t", "target_id"},
    "calibration": {"participant_id", "modality", "point_id", "point_x", "point_y", "t"},
}
REFUSED = object()  # what the spec says of a value the reader must refuse


def _digits(s: str) -> bool:
    return s != "" and all(c in _DIGITS for c in s)


def _spec_float(text: str, may_be_missing: bool):
    """``[+-]`` digits with an optional point (a digit on at least one side), an
    optional ``e[+-]digits``; finite.  Missing: empty or ``nan`` (any case, signed)."""
    body = text[1:] if text[:1] in ("+", "-") else text
    if text == "" or body.lower() == "nan":
        return math.nan if may_be_missing else REFUSED
    mantissa, e, exponent = body.lower().partition("e")
    if e and not _digits(exponent[1:] if exponent[:1] in ("+", "-") else exponent):
        return REFUSED
    whole, _, fraction = mantissa.partition(".")
    if not (whole or fraction) or any(part and not _digits(part) for part in (whole, fraction)):
        return REFUSED
    value = float(text)  # only plain ASCII syntax reaches this
    return value if math.isfinite(value) else REFUSED


def _spec_int(text: str):
    body = text[1:] if text[:1] in ("+", "-") else text
    if not _digits(body):
        return REFUSED
    value = int(text)
    return value if -2**63 <= value < 2**63 else REFUSED


def _expected(text: str, kind: str, may_be_missing: bool):
    """The value the spec gives ``text`` in a column of ``kind``, or REFUSED."""
    if "\x00" in text:
        return REFUSED  # text never holds a NUL byte
    if kind == "str":
        return text if text or may_be_missing else REFUSED
    if kind == "int":
        return _spec_int(text)
    if kind == "bool":
        return {"0": 0, "1": 1, "": MISSING_BOOL}.get(text, REFUSED)
    return _spec_float(text, may_be_missing)


def test_the_oracle_is_as_strict_as_the_spec():
    for text in ("1_0", " 1", "1 ", "\uff11", "\u0661", "1e", "1e+", ".", "+-1", "inf", "-Infinity", "1e999",
                 "0x10", "1,5", "\x001"):
        assert _expected(text, "float", True) is REFUSED, text
    for text in ("1_0", " 1", "\uff11", "+", "1.0", "1e3", "99999999999999999999"):
        assert _expected(text, "int", False) is REFUSED, text
    assert _expected("", "float", False) is REFUSED and _expected("nan", "float", False) is REFUSED
    assert math.isnan(_expected("NaN", "float", True)) and math.isnan(_expected("", "float", True))
    assert [_expected(t, "float", False) for t in ("-0.5", "+.5", "5.", "1E-3", "007")] == [-0.5, 0.5, 5.0, 1e-3, 7.0]
    assert _expected("-9223372036854775808", "int", False) == -2**63
    assert [_expected(t, "bool", True) for t in ("0", "1", "")] == [0, 1, MISSING_BOOL]
    assert _expected("2", "bool", True) is REFUSED and _expected("", "str", False) is REFUSED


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
        assert len(paths) == 1
        text, rows = _independent_parse(paths[0])
        assert "\x00" not in text, "accepted a file holding a NUL byte"
        header, body = rows[0], rows[1:]
        assert len(table) == len(body)
        assert all(len(r) == len(header) for r in body), "accepted a ragged row or a blank line"
        for col, kind, _ in COLUMNS[name]:
            if col not in header:
                assert col == "yaw" and np.isnan(table[col]).all()
                continue
            assert header.count(col) == 1, f"accepted {col!r} twice in the header"
            j = header.index(col)
            got = table[col].tolist()
            for r, value in zip(body, got):
                want = _expected(r[j], kind, col not in _NOT_EMPTY[name])
                assert want is not REFUSED, f"accepted {r[j]!r} in {name}.{col}, which the spec refuses"
                assert _same(value, want), (name, col, r[j], value)


_PROBLEM = re.compile(r"(?P<file>[^:\n]+):(?P<line>[0-9]+): (?P<column>[^:\n]+): (?P<message>[^\n\r]+)")
_META_KEYS = {"schema", "sampling"}


def _physical_lines(path: Path) -> int | None:
    try:
        data = path.read_bytes()
        if path.name.endswith(".gz"):
            data = gzip.decompress(data)
    except (OSError, EOFError, zlib.error):
        return None
    text = data.decode("utf-8", errors="replace")
    return text.count("\n") + text.count("\r") - text.count("\r\n") + 1


def _check_problem_lines(folder: Path, problems: list[str]) -> None:
    """Each problem is ``FILE:LINE: COLUMN: message`` naming a file of the folder, a
    line the file has (0: the whole file), and a column of that file (or ``-``)."""
    assert problems
    for p in problems:
        m = _PROBLEM.fullmatch(p)
        assert m, f"not FILE:LINE: COLUMN: message: {p!r}"
        file, line, column = m["file"], int(m["line"]), m["column"]
        assert (folder / file).is_file(), p
        schema_name = file.split(".")[0]
        allowed = _META_KEYS if file == "meta.json" else {c for c, _, _ in COLUMNS[schema_name]}
        assert column == "-" or column in allowed, p
        n = _physical_lines(folder / file)
        assert line == 0 or (n is not None and line <= n), (p, n)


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
            _check_problem_lines(folder, e.problems)
            assert inspect_dataset(folder)[1] == e.problems
            event("refused")
            return
        event("accepted")
        _check_equal_to_files(folder, ds)
        _check_rules(ds)


# --- one field of the hand-made dataset replaced: accepted exactly when the spec accepts it

def _free_columns(name: str, kind: str, required: bool) -> list[tuple[str, str]]:
    """(file, column) of columns no cross-row rule looks at, so the value alone decides."""
    skip = {"participant_id", "request_id", "t", "target_id", "wizard_guess_id", "modality", "point_id",
            "object_id", "colour", "shape", "size"}
    return [(f"{name}.csv", c) for c, k, _ in COLUMNS[name]
            if k == kind and c not in skip and (c in _NOT_EMPTY[name]) == required]


_TARGETS = {  # one kind of column each, drawn alike so that every kind is tried often
    "float that must not be empty": _free_columns("objects", "float", True) + _free_columns("calibration", "float", True),
    "float that may be empty": sum((_free_columns(n, "float", False) for n in ("objects", "datapoints", "calibration")), []),
    "bool": _free_columns("datapoints", "bool", False) + _free_columns("calibration", "bool", False),
    "text": _free_columns("datapoints", "str", False),
}
_SPECIAL = ["", " 1", "1 ", "1_0", "\uff11", "\u0661", "1.", ".5", "+.5e-3", "1e999", "-1e999", "nan", "NaN", "-nan",
            "inf", "-Infinity", "0x1p3", "1e", "e1", "--1", "1\x00", "a\x00b", "\x00", "2", "true", "-0", "0.0", "1e308"]
_VALUES = st.one_of(  # half the draws from the special list
    st.sampled_from(_SPECIAL),
    st.one_of(
        st.text(alphabet="0123456789+-.eE _nafiNIx\uff11\u0661,\x00", max_size=8),
        st.text(alphabet='ab \x00,"\r\n', max_size=6),
        st.floats().map(repr),  # nan, inf, 1e+308, 5e-324 ...
        st.floats(allow_nan=False).map(lambda x: f"{x:.3e}"),
        st.integers(-2**70, 2**70).map(str),
        st.text(max_size=6),
    ),
)


def _rfc4180(value: str) -> str:
    return '"' + value.replace('"', '""') + '"' if any(c in value for c in ',"\r\n') else value


_REQ, _OPT = "float that must not be empty", "float that may be empty"


@given(target=st.sampled_from(sorted(_TARGETS)), pick=st.integers(0, 63), row=st.integers(1, 63), text=_VALUES)
@example(_REQ, 0, 1, "nan")
@example(_REQ, 1, 2, "")
@example(_REQ, 2, 3, ".5")
@example(_OPT, 0, 1, "inf")
@example(_OPT, 5, 2, "-1e999")
@example(_OPT, 9, 3, "NaN")
@example(_OPT, 3, 4, " 1")
@example(_OPT, 7, 5, "1_0")
@example(_OPT, 11, 6, "\uff11")
@example(_OPT, 13, 7, "+.5e-3")
@example("bool", 0, 1, "2")
@example("bool", 1, 2, "")
@example("text", 0, 3, "a\x00b")
@example("text", 0, 4, 'say "a,b"\r\nc')
def test_a_field_is_accepted_exactly_when_the_spec_accepts_it(target, pick, row, text):
    file, col = _TARGETS[target][pick % len(_TARGETS[target])]
    name = file.removesuffix(".csv")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "ds"
        shutil.copytree(HANDMADE, folder)
        _, rows = _independent_parse(folder / file)
        i = 1 + (row - 1) % (len(rows) - 1)
        rows[i][rows[0].index(col)] = text
        (folder / file).write_bytes("".join(",".join(map(_rfc4180, r)) + "\n" for r in rows).encode("utf-8"))
        _, back = _independent_parse(folder / file)
        assert back == rows  # the file says what was meant
        kind = dict((c, k) for c, k, _ in COLUMNS[name])[col]
        want = _expected(text, kind, col not in _NOT_EMPTY[name])
        dataset, problems = inspect_dataset(folder)
        if want is REFUSED:
            assert dataset is None, f"accepted {text!r} in {file} {col}"
            _check_problem_lines(folder, problems)
            line = _row_lines(folder / file)[i - 1]
            assert any(p.startswith(f"{file}:{line}: {col}: ") for p in problems), (text, problems)
            event("refused")
        else:
            assert problems == [], f"refused {text!r} in {file} {col}, which the spec accepts: {problems}"
            assert _same(getattr(dataset, name)[col].tolist()[i - 1], want)
            event("accepted")


def _row_lines(path: Path) -> list[int]:
    """The physical line each data row starts on (the header is line 1)."""
    text, _ = _independent_parse(path)
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    next(reader)
    starts, line = [], reader.line_num
    for _ in reader:
        starts.append(line + 1)
        line = reader.line_num
    return starts
