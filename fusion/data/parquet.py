"""Parquet tables of ``mrfetch-dataset/1`` (the spec's "Parquet" section):
``datapoints`` and ``calibration`` may be stored as ``NAME.parquet`` instead of CSV,
with the same columns.

Types: floats as float64 (null or NaN missing), booleans as bool or integer 0/1
(null where the spec allows an empty flag), strings as UTF-8 strings (null or empty
is empty), ``request_id`` as an integer.  A problem names the file, the data row
(1-based) and the column: ``FILE:row N: COLUMN: message``; the parsed table's
``lines`` are those row numbers, so the cross-row checks name rows too.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from fusion.data import schema
from fusion.data.columnar import missing_column
from fusion.data.dataset import Table
from fusion.data.parsed import ParsedTable, Problems
from fusion.data.schema import COLUMNS, MISSING_BOOL

import pyarrow as pa
import pyarrow.parquet as pq

PARQUET_FILES = ("datapoints", "calibration")
SUFFIX = ".parquet"
ROW_GROUP_ROWS = 1 << 17


def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 42 else text[:40] + "..."


def read_parquet(path: Path, name: str, problems: Problems) -> ParsedTable | None:
    """Parse one Parquet table of the schema ``name``; None if it could not be read
    at all (problems say why)."""
    file = path.name
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as e:
        problems.add(file, 0, "-", f"not a readable Parquet file ({e})")
        return None
    n = table.num_rows
    decl = {col: (kind, required) for col, kind, required in COLUMNS[name]}
    names = table.column_names
    for col in sorted({c for c in names if names.count(c) > 1} & set(decl)):
        problems.add(file, 0, col, "column appears more than once")
    for col, (_, required) in decl.items():
        if required and col not in names:
            problems.add(file, 0, col, "required column missing")
    non_empty = schema.NON_EMPTY[name]
    lines = np.arange(1, n + 1, dtype=np.int64)
    columns: dict[str, np.ndarray] = {}
    bad: dict[str, np.ndarray] = {}
    interned: dict[str, str] = {}
    for col, (kind, _) in decl.items():
        if col not in names or names.count(col) > 1:
            columns[col] = missing_column(kind, n)
            continue
        values = table.column(col)
        arr, b = _convert(values, kind, col in non_empty, lines, file, col, problems, interned)
        if arr is None:  # the whole column has the wrong type
            arr, b = missing_column(kind, n), np.ones(n, bool)
        columns[col] = arr
        if b.any():
            bad[col] = b
    present = {c for c in names if c in decl}
    return ParsedTable(file, name, columns, lines, present, bad)


def _convert(values, kind, required, lines, file, col, problems, interned):
    t = values.type
    n = len(values)
    bad = np.zeros(n, bool)
    null = values.is_null().to_numpy(zero_copy_only=False) if values.null_count else np.zeros(n, bool)

    def empty_required(mask):
        if required:
            for i in np.flatnonzero(mask).tolist():
                problems.add(file, lines[i], col, "required value is empty")
            bad[mask] = True

    if kind == "float":
        if not pa.types.is_float64(t):
            problems.add(file, 0, col, f"expected float64, found {t}")
            return None, None
        arr = values.to_numpy()  # nulls become NaN
        empty_required(np.isnan(arr))
        return arr, bad
    if kind == "int":
        if not pa.types.is_integer(t):
            problems.add(file, 0, col, f"expected an integer type, found {t}")
            return None, None
        empty_required(null)
        arr = values.fill_null(0).to_numpy().astype(np.int64)
        if pa.types.is_unsigned_integer(t) and t.bit_width == 64:
            big = values.fill_null(0).to_numpy() > np.iinfo(np.int64).max
            for i in np.flatnonzero(big).tolist():
                problems.add(file, lines[i], col, f"integer out of range: {_show(int(values[i].as_py()))}")
            bad |= big
        return arr, bad
    if kind == "bool":
        if pa.types.is_boolean(t):
            arr = values.fill_null(False).to_numpy(zero_copy_only=False).astype(np.int8)
        elif pa.types.is_integer(t):
            raw = values.fill_null(0).to_numpy()
            wrong = ~null & (raw != 0) & (raw != 1)
            for i in np.flatnonzero(wrong).tolist():
                problems.add(file, lines[i], col, f"expected a boolean 0 or 1, found {_show(int(raw[i]))}")
            bad |= wrong
            arr = np.where(wrong, MISSING_BOOL, raw).astype(np.int8)
        else:
            problems.add(file, 0, col, f"expected bool or an integer 0/1, found {t}")
            return None, None
        arr[null] = MISSING_BOOL
        empty_required(null)
        return arr, bad
    # str
    if pa.types.is_dictionary(t) and (pa.types.is_string(t.value_type) or pa.types.is_large_string(t.value_type)):
        values = values.cast(t.value_type)
        t = values.type
    if not (pa.types.is_string(t) or pa.types.is_large_string(t)):
        problems.add(file, 0, col, f"expected UTF-8 strings, found {t}")
        return None, None
    arr = _strings(values.fill_null(""), interned)
    empty_required(arr == "")
    return arr, bad


def _strings(values, interned: dict) -> np.ndarray:
    """Object array of str, one str object per distinct value, shared by its rows."""
    out = []
    for chunk in values.chunks:
        d = chunk.dictionary_encode()
        words = np.empty(len(d.dictionary), dtype=object)
        words[:] = [interned.setdefault(w, w) for w in d.dictionary.to_pylist()]
        out.append(words[d.indices.to_numpy(zero_copy_only=False)])
    return np.concatenate(out) if out else np.zeros(0, object)


def _arrow_column(values: np.ndarray, kind: str):
    if kind == "float":
        return pa.array(np.asarray(values, np.float64))  # NaN stays NaN (missing either way)
    if kind == "int":
        return pa.array(np.asarray(values, np.int64))
    if kind == "bool":
        v = np.asarray(values)
        return pa.array(v == 1, mask=v == MISSING_BOOL)
    return pa.array(np.asarray(values, dtype=object).tolist(), type=pa.string()).dictionary_encode()


def write_parquet(table: Table, name: str, path) -> Path:
    """Write ``table`` (the schema ``name``, datapoints or calibration) as a Parquet
    file: the schema's columns in its order, then any extra ones; written beside
    and renamed, so a reader never sees half a file."""
    if name not in PARQUET_FILES:
        raise ValueError(f"only {', '.join(PARQUET_FILES)} may be Parquet, not {name!r}")
    path = Path(path)
    decl = [(col, kind) for col, kind, _ in COLUMNS[name] if col in table]
    missing = [col for col, _, required in COLUMNS[name] if required and col not in table]
    if missing:
        raise ValueError(f"cannot write {name}{SUFFIX}: required column(s) {missing} missing from the table")
    known = {c for c, _ in decl}
    extra = [(col, {"f": "float", "i": "int", "u": "int"}.get(np.asarray(table[col]).dtype.kind, "str"))
             for col in table.columns if col not in known]
    arrow = pa.table({col: _arrow_column(table[col], kind) for col, kind in decl + extra})
    tmp = path.with_name(path.name + ".part")
    pq.write_table(arrow, tmp, row_group_size=ROW_GROUP_ROWS, compression="zstd")
    os.replace(tmp, path)
    return path
