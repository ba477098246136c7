"""The reader's fast path: a plainly valid CSV file of ``mrfetch-dataset/1`` read a
whole column at a time by pyarrow's CSV reader, and the one conversion of a column
(:func:`converted`) that the careful parser of :mod:`fusion.data.reader` uses too.

:func:`parse_fast` never reports a problem: it returns None for any file it does not
take, and the careful parser then reads the file and names each problem's line.  It
takes a file only when the careful parser would give exactly the same columns: no
``"`` and no control byte but ``\\n`` (a row is a line), no line near the csv module's
field limit, valid UTF-8, spaces only inside string columns, no number written as
``nan``, and the header and every value as :mod:`fusion.data.columns` checks them.
"""
from __future__ import annotations

import codecs
import csv
import gzip
import zlib
from pathlib import Path

import numpy as np

from fusion.data.columns import header_columns, missing_column, parse_cell, refused, shared_strings
from fusion.data.parsed import ParsedTable
from fusion.data.schema import COLUMNS

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pa_csv

BLOCK_BYTES = 1 << 24  # bytes scanned at a time by the byte checks, and pyarrow's block size
# Bytes no fast-path file holds: control bytes other than the line feed, and the quote.
_REFUSED = bytes([*range(0, 10), *range(11, 32), ord('"')])
_KEPT = bytes(b for b in range(256) if b not in _REFUSED)


class _Decline(ValueError):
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
    types = {col: pa.float64() if decl[col] == "float" else words for col in wanted}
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
        arr, empty, spaces_in = converted(values, kind, interned)
        spaces -= spaces_in
        if any(mask.any() for mask in refused(arr, kind, name, col, empty)):
            raise _Decline  # a value the careful parser names
        columns[col] = arr
    if spaces:
        raise _Decline  # a space in a number or in an ignored column: the careful parser decides
    lines = np.arange(2, n + 2, dtype=np.int64)  # the header is line 1; no field spans lines
    return ParsedTable(path.name, name, columns, lines, set(position))


_DTYPES = {"bool": np.int8, "int": np.int64}


def texts_column(values: list[str], kind: str):
    """A column's field texts as :func:`converted` takes them (what pyarrow's CSV reader
    gives the fast path): float64 (an empty field null), else dictionary-encoded text.
    Raises ValueError (pyarrow's ArrowInvalid) at a text pyarrow reads as no number."""
    texts = pa.array(values, pa.string())
    if kind == "float":
        texts = pc.if_else(pc.equal(texts, ""), pa.scalar(None, pa.string()), texts).cast(pa.float64())
    else:
        texts = texts.dictionary_encode()
    return pa.chunked_array([texts])


def converted(values, kind: str, interned: dict) -> tuple[np.ndarray, np.ndarray, int]:
    """One column's conversion, for the fast path and the careful parser alike: a
    column as pyarrow holds it (float64 for floats, dictionary-encoded text for the
    other kinds) as ``(array, empty, spaces)``, the schema's numpy array, its mask of
    empty fields and the number of spaces in its text fields.  Floats are pyarrow's
    (correctly rounded: the bits of ``float()``); every distinct text of the other kinds
    goes through :func:`~fusion.data.columns.parse_cell`, strings shared
    (``interned``).  Raises ValueError at a value :func:`parse_cell` would not give
    the same way (a NaN written out, a text no value of the kind): the careful parser
    then names it."""
    if kind == "float":
        arr = values.to_numpy()  # nulls become NaN
        empty = np.isnan(arr)
        if empty.sum() != values.null_count:
            raise _Decline  # 'nan' written out: parse_cell judges that text
        return arr, empty, 0
    out, empty, spaces = [], [], 0
    for chunk in values.chunks:
        words = chunk.dictionary.to_pylist()
        idx = chunk.indices.to_numpy(zero_copy_only=False)
        if kind == "str":
            if words:
                spaces += int(np.dot(np.bincount(idx, minlength=len(words)), [w.count(" ") for w in words]))
            out.append(shared_strings(words, idx, interned))
        else:
            out.append(np.array([parse_cell(kind, w) for w in words], _DTYPES[kind])[idx])
        empty.append(idx == words.index("") if "" in words else np.zeros(len(idx), bool))
    if not out:
        return np.zeros(0, _DTYPES.get(kind, object)), np.zeros(0, bool), spaces
    return np.concatenate(out), np.concatenate(empty), spaces
