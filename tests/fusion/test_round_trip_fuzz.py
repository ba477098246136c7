"""Generated valid datasets survive write -> read exactly (every float bit, -0.0,
subnormals and 1e308 included; any text but NUL: quotes, commas, CR, LF, non-ASCII),
and writing what was read gives the same bytes.  Examples per run: the hypothesis
profile's (tests/conftest.py; 500 in CI, derandomized)."""
from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fusion.data.dataset import Dataset, Table
from fusion.data.reader import read_dataset
from fusion.data.schema import (
    CALIBRATION_COLUMNS,
    DATAPOINT_COLUMNS,
    MISSING_BOOL,
    OBJECT_COLUMNS,
    SCHEMA,
    SENSOR_COLUMNS,
)
from fusion.data.writer import write_dataset

_DTYPES = {"str": object, "float": np.float64, "int": np.int64, "bool": np.int8}
# Any text the format can hold: every code point but NUL (and the surrogates, which UTF-8 cannot encode).
TEXT = st.text(st.characters(exclude_characters="\x00", exclude_categories=("Cs",)), max_size=8)
IDS = st.text(st.characters(exclude_characters="\x00", exclude_categories=("Cs",)), min_size=1, max_size=5)
_LETTERS = st.text(st.characters(min_codepoint=ord("a"), max_codepoint=ord("z")), min_size=1, max_size=5)
WORD = st.one_of(_LETTERS, st.tuples(_LETTERS, st.sampled_from("-_"), _LETTERS).map("".join))  # [a-z]+([-_][a-z]+)*
FINITE = st.floats(allow_nan=False, allow_infinity=False)  # -0.0, 5e-324, 1.7976931348623157e308 ...
SENSOR = st.one_of(FINITE, st.just(math.nan))  # NaN: not tracked, an empty field
FLAG = st.sampled_from([0, 1, MISSING_BOOL])


def _column(draw, kind: str, n: int, required: bool) -> list:
    if kind == "float":
        return draw(arrays(np.float64, n, elements=FINITE if required else SENSOR)).tolist()
    if kind == "bool":
        return draw(arrays(np.int8, n, elements=FLAG)).tolist()
    return draw(st.lists(TEXT, min_size=n, max_size=n))


def _sensors(draw, columns: dict, n: int) -> None:
    """The sensor columns (head, hands) of ``n`` rows, drawn as one block per kind."""
    for kind, dtype, elements in (("float", np.float64, SENSOR), ("bool", np.int8, FLAG)):
        names = [c for c, k in SENSOR_COLUMNS if k == kind]
        block = draw(arrays(dtype, (n, len(names)), elements=elements))
        for j, c in enumerate(names):
            columns[c] += block[:, j].tolist()


def _table(columns: dict, decl) -> Table:
    return Table({c: np.array(columns[c], dtype=_DTYPES[k]) for c, k, _ in decl})


@st.composite
def datasets(draw) -> Dataset:
    pids = draw(st.lists(IDS, min_size=1, max_size=3, unique=True))
    ob = {c: [] for c, _, _ in OBJECT_COLUMNS}
    dp = {c: [] for c, _, _ in DATAPOINT_COLUMNS}
    for pid in pids:
        oids = draw(st.lists(IDS, min_size=1, max_size=3, unique=True))
        n = len(oids)
        ob["participant_id"] += [pid] * n
        ob["object_id"] += oids
        for c in ("x", "y", "z"):
            ob[c] += _column(draw, "float", n, True)
        for c in ("colour", "shape", "size"):
            ob[c] += draw(st.lists(WORD, min_size=n, max_size=n))
        ob["yaw"] += _column(draw, "float", n, False)
        for r in range(draw(st.integers(1, 2))):
            m = draw(st.integers(1, 3))
            dp["participant_id"] += [pid] * m
            dp["request_id"] += [r] * m
            dp["t"] += sorted(_column(draw, "float", m, True))
            _sensors(draw, dp, m)
            dp["speaking"] += _column(draw, "bool", m, False)
            dp["speech_text"] += _column(draw, "str", m, False)
            dp["target_id"] += [draw(st.sampled_from(oids))] * m
            dp["wizard_guess_id"] += draw(st.lists(st.sampled_from([""] + oids), min_size=m, max_size=m))
    cal = None
    if draw(st.booleans()):
        k = draw(st.integers(1, 4))
        cal = {"participant_id": sorted(draw(st.lists(st.sampled_from(pids), min_size=k, max_size=k))),
               "modality": draw(st.lists(st.sampled_from(["head", "left", "right"]), min_size=k, max_size=k)),
               "point_id": draw(st.lists(IDS, min_size=k, max_size=k)),
               "t": sorted(_column(draw, "float", k, True)),  # sorted: non-decreasing within any point
               "point_x": _column(draw, "float", k, True), "point_y": _column(draw, "float", k, True)}
        cal.update({c: [] for c, _ in SENSOR_COLUMNS})
        _sensors(draw, cal, k)
    meta = {"schema": SCHEMA, "description": draw(TEXT),
            **draw(st.sampled_from([{}, {"sampling": "event"}, {"sampling": 60}, {"sampling": 7.5}]))}
    return Dataset(meta, _table(ob, OBJECT_COLUMNS), _table(dp, DATAPOINT_COLUMNS),
                   _table(cal, CALIBRATION_COLUMNS) if cal is not None else None)


@given(ds=datasets(), compress=st.sampled_from([False, True, frozenset({"datapoints"})]))
def test_write_read_round_trip_is_exact_and_rewrites_the_same_bytes(ds, compress):
    compress = set(compress) if isinstance(compress, frozenset) else compress
    with tempfile.TemporaryDirectory() as tmp:
        a = write_dataset(ds, Path(tmp) / "a", compress=compress)
        back = read_dataset(a)
        assert back.equals(ds)
        for name in ("objects", "datapoints", "calibration"):
            if getattr(ds, name) is not None:  # floats bit for bit: -0.0 and 0.0 differ here
                for c in getattr(ds, name).columns:
                    if getattr(ds, name)[c].dtype.kind == "f":
                        assert getattr(back, name)[c].tobytes() == np.asarray(getattr(ds, name)[c]).tobytes()
        b = write_dataset(back, Path(tmp) / "b", compress=compress)
        files = sorted(p.name for p in a.iterdir())
        assert files == sorted(p.name for p in b.iterdir())
        for f in files:
            assert (a / f).read_bytes() == (b / f).read_bytes(), f
