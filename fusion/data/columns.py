"""A table's columns as every reader of ``mrfetch-dataset/1`` checks them: the header's
columns, the missing column, the values a converted column refuses, and strings
shared by their rows.  One set of rules for the careful CSV parser
(:mod:`fusion.data.reader`), the CSV fast path (:mod:`fusion.data.columnar`) and
Parquet (:mod:`fusion.data.parquet`); each reports (or, the fast path, declines) in
its own terms."""
from __future__ import annotations

import numpy as np

from fusion.data.schema import COLUMNS, MISSING_BOOL, NON_EMPTY

BOOL_CODES = {"0": 0, "1": 1, "": MISSING_BOOL}  # a bool field's text and its code


def show(value, limit: int = 40) -> str:
    """A value as a message quotes it: its repr, a long text cut to ``limit`` characters."""
    if isinstance(value, str) and len(value) > limit:
        value = value[:limit] + "..."
    return repr(value)


def header_columns(names, name: str) -> tuple[dict[str, int], list[tuple[str, int, int]], list[str]]:
    """The header ``names`` of a table of the schema ``name``: ``(position, twice,
    missing)``, the index of each schema column's first occurrence, each later
    occurrence of a schema column as ``(column, first index, index)``, and the required
    columns the header lacks."""
    declared = {col: required for col, _, required in COLUMNS[name]}
    position: dict[str, int] = {}
    twice = []
    for j, col in enumerate(names):
        if col not in declared:
            continue
        if col in position:
            twice.append((col, position[col], j))
        else:
            position[col] = j
    missing = [col for col, required in declared.items() if required and col not in position]
    return position, twice, missing


def missing_column(kind: str, n: int) -> np.ndarray:
    """The column of an optional field absent from the header: every value missing."""
    if kind == "float":
        return np.full(n, np.nan)
    if kind == "int":
        return np.zeros(n, np.int64)
    if kind == "bool":
        return np.full(n, MISSING_BOOL, np.int8)
    return np.full(n, "", dtype=object)


def refused(arr: np.ndarray, kind: str, name: str, col: str, empty: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The values a converted column ``col`` of the table ``name`` refuses, as masks
    ``(not_finite, required_empty)``: a float that is not finite (``inf`` everywhere,
    NaN where the column must not be empty and the field was not empty), and an empty
    field (``empty``: the reader's own notion of it) where the column must not be
    empty.  Every integer is required."""
    required = empty if col in NON_EMPTY[name] or kind == "int" else np.zeros(len(arr), bool)
    if kind != "float":
        return np.zeros(len(arr), bool), required
    not_finite = np.isinf(arr)
    if col in NON_EMPTY[name]:
        not_finite |= np.isnan(arr) & ~empty
    return not_finite, required


def shared_strings(words: list, indices: np.ndarray, interned: dict) -> np.ndarray:
    """The object array ``words[indices]`` with one str object per distinct value
    (``interned``, shared across a file's columns): a dictionary-encoded column's
    rows without a copy of each string."""
    table = np.empty(len(words), dtype=object)
    table[:] = [interned.setdefault(w, w) for w in words]
    return table[indices]
