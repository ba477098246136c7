"""The reader's fast path: a plainly valid CSV file of ``mrfetch-dataset/1`` read a
whole column at a time by pyarrow's CSV reader.

:func:`parse_fast` never reports a problem: it returns None for any file it does not
take, and the careful parser of :mod:`fusion.data.reader` then reads the file and names
each problem's line.  It takes a file only when the careful parser would give exactly
the same columns: no ``"`` and no control byte but ``\\n`` (a row is a line), no line
near the csv module's field limit, valid UTF-8, spaces only inside string columns, the
header's columns and every value as :mod:`fusion.data.columns` checks them, no number
written as ``nan`` or ``inf``.
"""
from __future__ import annotations

import codecs
import csv
import gzip
import zlib
from pathlib import Path

import numpy as np

from fusion.data.columns import BOOL_CODES, header_columns, missing_column, refused, shared_strings
from fusion.data.parsed import ParsedTable
from fusion.data.schema import COLUMNS, MISSING_BOOL

import pyarrow as pa
import pyarrow.csv as pa_csv

BLOCK_BYTES = 1 << 24  # bytes scanned at a time by the byte checks, and pyarrow's block size
# Bytes no fast-path file holds: control bytes other than the line feed, and the quote.
_REFUSED = bytes([*range(0, 10), *range(11, 32), ord('"')])
_KEPT = bytes(b for b in range(256) if b not in _REFUSED)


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
    position, twice, missing = header_columns(header, name)
    if twice or missing:
        raise _Decline  # the careful parser names them
    decl = {col: kind for col, kind, _ in COLUMNS[name]}
    wanted = [col for col in decl if col in position]
    words = pa.dictionary(pa.int32(), pa.string())  # strings and flags: each distinct value once
    types = {col: {"float": pa.float64(), "int": pa.int64()}.get(decl[col], words) for col in wanted}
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
    interned: dict[str, str] = {}
    columns = {}
    for col, kind in decl.items():
        if col not in position:
            columns[col] = missing_column(kind, n)
            continue
        values = table.column(col)
        table = table.drop_columns([col])  # frees the Arrow copy as its numpy one is made
        if kind in ("float", "int"):
            arr, empty = _numbers(values, kind)
        elif kind == "bool":
            arr = _flags(values)
            empty = arr == MISSING_BOOL
        else:
            arr, empty, spaces_in = _strings(values, interned)
            spaces -= spaces_in
        if any(mask.any() for mask in refused(arr, kind, name, col, empty)):
            raise _Decline  # a value the careful parser names
        columns[col] = arr
    if spaces:
        raise _Decline  # a space in a number or in an ignored column: the careful parser decides
    lines = np.arange(2, n + 2, dtype=np.int64)  # the header is line 1; no field spans lines
    return ParsedTable(path.name, name, columns, lines, set(position))


def _numbers(values, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """The column and its mask of empty fields (nulls)."""
    nulls = values.null_count
    if kind == "int":
        empty = values.is_null().to_numpy(zero_copy_only=False) if nulls else np.zeros(len(values), bool)
        return values.fill_null(0).to_numpy().astype(np.int64, copy=False), empty
    arr = values.to_numpy()  # nulls become NaN
    empty = np.isnan(arr)
    if empty.sum() != nulls:  # 'nan' written out: the careful parser judges that text
        raise _Decline
    return arr, empty


def _chunks(values):
    for chunk in values.chunks:
        yield chunk.dictionary.to_pylist(), chunk.indices.to_numpy(zero_copy_only=False)


def _flags(values) -> np.ndarray:
    out = []
    for words, idx in _chunks(values):
        if not set(words) <= BOOL_CODES.keys():
            raise _Decline
        out.append(np.array([BOOL_CODES[w] for w in words], np.int8)[idx] if words else np.zeros(0, np.int8))
    return np.concatenate(out) if out else np.zeros(0, np.int8)


def _strings(values, interned: dict) -> tuple[np.ndarray, np.ndarray, int]:
    """The column (:func:`~fusion.data.columns.shared_strings`), its mask of empty
    fields and the number of spaces in its fields."""
    out, empty, spaces = [], [], 0
    for words, idx in _chunks(values):
        if words:
            spaces += int(np.dot(np.bincount(idx, minlength=len(words)), [w.count(" ") for w in words]))
        out.append(shared_strings(words, idx, interned))
        empty.append(idx == words.index("") if "" in words else np.zeros(len(idx), bool))
    if not out:
        return np.zeros(0, object), np.zeros(0, bool), spaces
    return np.concatenate(out), np.concatenate(empty), spaces
