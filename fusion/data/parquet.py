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

from fusion.data.columns import header_columns, missing_column, report_refused, shared_strings, show
from fusion.data.dataset import Table
from fusion.data.parsed import ParsedTable, Problems
from fusion.data.schema import COLUMNS, MISSING_BOOL

import pyarrow as pa
import pyarrow.parquet as pq

PARQUET_FILES = ("datapoints", "calibration")
SUFFIX = ".parquet"
ROW_GROUP_ROWS = 1 << 17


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
    names = table.column_names
    position, twice, missing = header_columns(names, name)
    for col in sorted({col for col, _, _ in twice}):
        problems.add(file, 0, col, "column appears more than once")
    for col in missing:
        problems.add(file, 0, col, "required column missing")
    lines = np.arange(1, n + 1, dtype=np.int64)
    columns: dict[str, np.ndarray] = {}
    bad: dict[str, np.ndarray] = {}
    interned: dict[str, str] = {}
    for col, kind, _ in COLUMNS[name]:
        if col not in position or names.count(col) > 1:
            columns[col] = missing_column(kind, n)
            continue
        arr, b = _convert(table.column(col), kind, name, col, lines, file, problems, interned)
        if arr is None:  # the whole column has the wrong type
            arr, b = missing_column(kind, n), np.ones(n, bool)
        columns[col] = arr
        if b.any():
            bad[col] = b
    return ParsedTable(file, name, columns, lines, set(position), bad)


def _convert(values, kind, name, col, lines, file, problems, interned):
    """The column as numpy and its mask of bad values, each problem reported with its
    row; (None, None) when the column's type is wrong."""
    t = values.type
    n = len(values)
    bad = np.zeros(n, bool)
    null = values.is_null().to_numpy(zero_copy_only=False) if values.null_count else np.zeros(n, bool)
    if kind == "float":
        if not pa.types.is_float64(t):
            problems.add(file, 0, col, f"expected float64, found {t}")
            return None, None
        arr = values.to_numpy()  # nulls become NaN
        null = np.isnan(arr)  # null or NaN: missing either way
    elif kind == "int":
        if not pa.types.is_integer(t):
            problems.add(file, 0, col, f"expected an integer type, found {t}")
            return None, None
        raw = values.fill_null(0).to_numpy()
        arr = raw.astype(np.int64)
        if pa.types.is_unsigned_integer(t) and t.bit_width == 64:
            bad = raw > np.iinfo(np.int64).max
            for i in np.flatnonzero(bad).tolist():
                problems.add(file, lines[i], col, f"integer out of range: {show(int(raw[i]))}")
    elif kind == "bool":
        if pa.types.is_boolean(t):
            arr = values.fill_null(False).to_numpy(zero_copy_only=False).astype(np.int8)
        elif pa.types.is_integer(t):
            raw = values.fill_null(0).to_numpy()
            bad = ~null & (raw != 0) & (raw != 1)
            for i in np.flatnonzero(bad).tolist():
                problems.add(file, lines[i], col, f"expected a boolean 0 or 1, found {show(int(raw[i]))}")
            arr = np.where(bad, MISSING_BOOL, raw).astype(np.int8)
        else:
            problems.add(file, 0, col, f"expected bool or an integer 0/1, found {t}")
            return None, None
        arr[null] = MISSING_BOOL
    else:
        if pa.types.is_dictionary(t) and (pa.types.is_string(t.value_type) or pa.types.is_large_string(t.value_type)):
            values = values.cast(t.value_type)
            t = values.type
        if not (pa.types.is_string(t) or pa.types.is_large_string(t)):
            problems.add(file, 0, col, f"expected UTF-8 strings, found {t}")
            return None, None
        arr = _strings(values.fill_null(""), interned)
        null = arr == ""
    return arr, report_refused(arr, kind, name, col, null, bad, lambda i: show(float(arr[i])), file, lines, problems)


def _strings(values, interned: dict) -> np.ndarray:
    """The column as shared strings (:func:`~fusion.data.columns.shared_strings`)."""
    out = []
    for chunk in values.chunks:
        d = chunk.dictionary_encode()
        out.append(shared_strings(d.dictionary.to_pylist(), d.indices.to_numpy(zero_copy_only=False), interned))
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
