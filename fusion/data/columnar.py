"""The reader's fast path: a plainly valid CSV file of ``mrfetch-dataset/1`` parsed a
whole column at a time by pyarrow's CSV reader (multithreaded C++).

It never reports a problem.  It takes a file only when every check below passes and
otherwise returns None; the careful line-by-line parser of :mod:`fusion.data.reader`
then reads the file and names each problem's file, line and column.  The checks are
stricter than the format on purpose, so anything unusual (quoting, carriage returns,
control bytes, a number that only the careful parser may accept or refuse, such as
``inf``, ``nan`` or `` 1``) goes the careful way and gets exactly its verdict:

* no ``"`` and no control byte but ``\\n`` anywhere (so a row is a line, a field is
  what lies between two commas, and the rows' line numbers are known), no line near
  the csv module's field limit (whose fields the careful parser may refuse), valid UTF-8,
  the header with every required column once, every row with the header's number
  of fields (pyarrow refuses a row with another number, and a blank line);
* spaces only inside the schema's string columns (counted: the file's spaces equal
  the header's plus the string cells'), as pyarrow's numbers would skip them;
* numbers that pyarrow parses (decimal syntax; its conversion is correctly rounded,
  the same bits as ``float()``), finite; integers within int64;
* booleans ``0``, ``1`` or empty; no empty value where the schema requires one.
"""
from __future__ import annotations

import codecs
import csv
import gzip
import zlib
from pathlib import Path

import numpy as np

from fusion.data import schema
from fusion.data.parsed import ParsedTable
from fusion.data.schema import COLUMNS, MISSING_BOOL

import pyarrow as pa
import pyarrow.csv as pa_csv

BLOCK_BYTES = 1 << 24  # bytes scanned at a time by the byte checks, and pyarrow's block size
# Bytes no fast-path file holds: control bytes other than the line feed, and the quote.
_REFUSED = bytes([*range(0, 10), *range(11, 32), ord('"')])
_KEPT = bytes(b for b in range(256) if b not in _REFUSED)
_BOOL_CODES = {"0": 0, "1": 1, "": MISSING_BOOL}


def missing_column(kind: str, n: int) -> np.ndarray:
    """The column of an optional field absent from the header: every value missing."""
    if kind == "float":
        return np.full(n, np.nan)
    if kind == "int":
        return np.zeros(n, np.int64)
    if kind == "bool":
        return np.full(n, MISSING_BOOL, np.int8)
    return np.full(n, "", dtype=object)


class _Decline(Exception):
    """The fast path does not take this file; the careful parser will."""


def parse_fast(path: Path, name: str) -> ParsedTable | None:
    """The parsed table of a plainly valid CSV file of the schema ``name`` (checks in
    the module docstring), or None: a check failed."""
    if not path.is_file():
        return None
    try:
        header, spaces = _scan(path)
        return _parse(path, name, header, spaces)
    except (_Decline, OSError, EOFError, zlib.error, ValueError, pa.ArrowException):
        return None  # gzip and read errors included: the careful parser reports them


def _open(path: Path):
    return gzip.open(path, "rb") if path.name.endswith(".gz") else open(path, "rb")


def _scan(path: Path) -> tuple[list[str], int]:
    """The header's field names and the number of spaces outside it; raises
    _Decline at a refused byte, a missing header or invalid UTF-8."""
    utf8 = codecs.getincrementaldecoder("utf-8")()
    spaces = 0
    first = b""
    # A line longer than the csv module's field limit may hold a field the careful parser
    # refuses: such a line holds a whole aligned window of a quarter of the limit.
    window = max(1, csv.field_size_limit() // 4)
    with _open(path) as f:
        while block := f.read(BLOCK_BYTES):
            if block.translate(None, _KEPT):
                raise _Decline
            if any(block.find(b"\n", a, a + window) < 0 for a in range(0, len(block) - window + 1, window)):
                raise _Decline
            if not block.isascii():
                utf8.decode(block)  # UnicodeDecodeError (a ValueError) declines
            if not first:
                first = block
            spaces += block.count(b" ")
        utf8.decode(b"", final=True)
    eol = first.find(b"\n")
    if eol < 0:
        raise _Decline  # a header alone, nothing, or a header longer than a block
    line = first[:eol].decode("utf-8").removeprefix("\ufeff")  # a byte-order mark is tolerated
    return line.split(","), spaces - line.count(" ")


def _parse(path: Path, name: str, header: list[str], spaces: int) -> ParsedTable:
    decl = {col: (kind, required) for col, kind, required in COLUMNS[name]}
    position: dict[str, int] = {}
    for j, col in enumerate(header):
        if col in position and col in decl:
            raise _Decline  # a declared column twice: the careful parser says so
        position.setdefault(col, j)
    if any(required and col not in position for col, (_, required) in decl.items()):
        raise _Decline
    wanted = [col for col in decl if col in position]
    words = pa.dictionary(pa.int32(), pa.string())  # strings and flags: each distinct value once
    types = {col: {"float": pa.float64(), "int": pa.int64()}.get(decl[col][0], words) for col in wanted}
    table = pa_csv.read_csv(
        path,
        read_options=pa_csv.ReadOptions(column_names=header, skip_rows=1, block_size=BLOCK_BYTES),
        parse_options=pa_csv.ParseOptions(ignore_empty_lines=False),
        convert_options=pa_csv.ConvertOptions(column_types=types, include_columns=wanted, null_values=[""],
                                              strings_can_be_null=False, quoted_strings_can_be_null=False),
    )
    n = table.num_rows
    if n == 0:
        raise _Decline
    non_empty = schema.NON_EMPTY[name]
    interned: dict[str, str] = {}
    columns = {}
    for col, (kind, _) in decl.items():
        if col not in position:
            columns[col] = missing_column(kind, n)
            continue
        values = table.column(col)
        table = table.drop_columns([col])  # frees the Arrow copy as its numpy one is made
        if kind in ("float", "int"):
            columns[col] = _numbers(values, kind, col in non_empty)
        elif kind == "bool":
            columns[col] = _flags(values, col in non_empty)
        else:
            columns[col], spaces_in = _strings(values, col in non_empty, interned)
            spaces -= spaces_in
    if spaces:
        raise _Decline  # a space in a number or in an ignored column: the careful parser decides
    lines = np.arange(2, n + 2, dtype=np.int64)  # the header is line 1; no field spans lines
    return ParsedTable(path.name, name, columns, lines, set(position) & set(decl))


def _numbers(values, kind: str, required: bool) -> np.ndarray:
    nulls = values.null_count
    if nulls and (required or kind == "int"):
        raise _Decline
    arr = values.to_numpy()  # nulls become NaN
    if kind == "int":
        return arr.astype(np.int64, copy=False)
    finite = np.isfinite(arr)
    if (~finite).sum() != nulls:  # 'nan' or 'inf' written out, or an overflow
        raise _Decline
    return arr


def _chunks(values):
    for chunk in values.chunks:
        yield chunk.dictionary.to_pylist(), chunk.indices.to_numpy(zero_copy_only=False)


def _flags(values, required: bool) -> np.ndarray:
    out = []
    for words, idx in _chunks(values):
        if not set(words) <= _BOOL_CODES.keys() or (required and "" in words):
            raise _Decline
        out.append(np.array([_BOOL_CODES[w] for w in words], np.int8)[idx] if words else np.zeros(0, np.int8))
    return np.concatenate(out) if out else np.zeros(0, np.int8)


def _strings(values, required: bool, interned: dict) -> tuple[np.ndarray, int]:
    """Object array of str (one str object per distinct value, shared by its rows)
    and the number of spaces in the cells."""
    out, spaces = [], 0
    for words, idx in _chunks(values):
        if required and "" in words:
            raise _Decline
        table = np.empty(len(words), dtype=object)
        table[:] = [interned.setdefault(w, w) for w in words]
        counts = np.bincount(idx, minlength=len(words)) if len(words) else np.zeros(0, np.int64)
        spaces += int(np.dot(counts, [w.count(" ") for w in words])) if len(words) else 0
        out.append(table[idx])
    return (np.concatenate(out) if out else np.zeros(0, object)), spaces
