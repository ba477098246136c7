"""The rules of one field, one row and one column of ``mrfetch-dataset/1``, shared by
every reader: :func:`parse_cell` (a field's text), :func:`parse_row` (a row given as a
mapping: live rows, a participant's tables), and for whole columns the header's columns,
the missing column, the values a converted column refuses and shared strings.  The
careful CSV parser (:mod:`fusion.data.reader`), the CSV fast path
(:mod:`fusion.data.columnar`) and Parquet (:mod:`fusion.data.parquet`) each report (or,
the fast path, decline) by these rules in their own terms.  :mod:`fusion.data.reader`
gives ``parse_cell``, ``parse_row`` and ``RowError`` too."""
from __future__ import annotations

import math
import re

import numpy as np

from fusion.data.schema import COLUMNS, MISSING_BOOL, NON_EMPTY

BOOL_CODES = {"0": 0, "1": 1, "": MISSING_BOOL}  # a bool field's text and its code
_FLOAT_RE = re.compile(r"[+-]?(?:(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|inf|infinity|nan)",
                       re.ASCII | re.IGNORECASE)
_INT_RE = re.compile(r"[+-]?[0-9]+", re.ASCII)
_INT64_MAX = np.iinfo(np.int64).max
_INT64_MIN = np.iinfo(np.int64).min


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


def report_refused(arr: np.ndarray, kind: str, name: str, col: str, empty: np.ndarray, bad: np.ndarray,
                   shown, file: str, lines: np.ndarray, problems) -> np.ndarray:
    """Reports each value :func:`refused` refuses and ``bad`` does not hold already, as
    ``file``, its line in ``lines``, ``col`` and a message quoting ``shown(i)``; returns
    ``bad`` with them."""
    not_finite, required_empty = refused(arr, kind, name, col, empty)
    for i in np.flatnonzero(not_finite & ~bad).tolist():
        problems.add(file, lines[i], col, f"must be a finite number, found {shown(i)}")
    for i in np.flatnonzero(required_empty & ~bad).tolist():
        problems.add(file, lines[i], col, "required value is empty")
    return bad | not_finite | required_empty


def shared_strings(words: list, indices: np.ndarray, interned: dict) -> np.ndarray:
    """The object array ``words[indices]`` with one str object per distinct value
    (``interned``, shared across a file's columns): a dictionary-encoded column's
    rows without a copy of each string."""
    table = np.empty(len(words), dtype=object)
    table[:] = [interned.setdefault(w, w) for w in words]
    return table[indices]


def parse_cell(kind: str, text: str):
    """One field's text converted as the reader converts it: a str, a float (NaN
    when empty), an int, or a bool code (0, 1, MISSING_BOOL when empty).
    ValueError with the reader's message when the text is no value of the kind
    (the reader's slow path, which names a bad value, is this function)."""
    if kind == "str":
        return text
    if kind == "bool":
        code = BOOL_CODES.get(text)
        if code is None:
            raise ValueError(f"expected a boolean 0 or 1, found {show(text)}")
        return code
    if kind == "float":
        if text == "":
            return math.nan
        if not _FLOAT_RE.fullmatch(text):
            raise ValueError(f"expected a number, found {show(text)}")
        value = float(text)
        if math.isinf(value):  # inf and overflow (1e999) are refused everywhere
            raise ValueError(f"must be a finite number, found {show(text)}")
        return value
    if kind == "int":
        if text == "":
            raise ValueError("required value is empty")
        if not _INT_RE.fullmatch(text):
            raise ValueError(f"expected an integer, found {show(text)}")
        if not _INT64_MIN <= int(text) <= _INT64_MAX:
            raise ValueError(f"integer out of range: {show(text)}")
        return int(text)
    raise ValueError(f"unknown column kind {kind!r}")  # pragma: no cover - schema is data


class RowError(ValueError):
    """A bad field of one row (:func:`parse_row`): ``column`` and ``message``."""

    def __init__(self, column: str, message: str):
        self.column, self.message = column, message
        super().__init__(f"{column}: {message}")


def _missing_value(value) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def _number_cell(kind: str, value):
    """A field given as a number (or None) rather than text, with the rules of
    :func:`parse_cell`: NaN or None is an empty field."""
    if isinstance(value, (bool, np.bool_)) and kind != "bool":
        raise ValueError(f"expected {'a number' if kind == 'float' else 'an integer'}, found {value!r}")
    if kind == "str":
        if _missing_value(value):
            return ""
        raise ValueError(f"expected text, found {value!r}")
    if not isinstance(value, (int, float, np.integer, np.floating, type(None))):
        raise ValueError(f"expected a number, found {show(repr(value))}")
    if kind == "float":
        value = math.nan if value is None else float(value)
        if math.isinf(value):
            raise ValueError(f"must be a finite number, found {value!r}")
        return value
    if kind == "bool":
        if _missing_value(value) or value == MISSING_BOOL:  # MISSING_BOOL: a Table row's empty field
            return MISSING_BOOL
        if value == 0 or value == 1:
            return int(value)
        raise ValueError(f"expected a boolean 0 or 1, found {value!r}")
    # int
    if _missing_value(value):
        raise ValueError("required value is empty")
    if not float(value).is_integer():
        raise ValueError(f"expected an integer, found {value!r}")
    if not _INT64_MIN <= int(value) <= _INT64_MAX:
        raise ValueError(f"integer out of range: {value!r}")
    return int(value)


# per schema file: (column, kind, required, must not be empty), in schema order
_ROW_RULES = {name: tuple((col, kind, required, col in NON_EMPTY[name]) for col, kind, required in cols)
              for name, cols in COLUMNS.items()}
# A live person's rows: what only a recording knows (the study's target, the wizard's
# guess) may be left out or empty; every other rule is the file's.
RECORDING_ONLY = ("target_id", "wizard_guess_id")
_LIVE_RULES = tuple((col, kind, required and col not in RECORDING_ONLY, non_empty and col not in RECORDING_ONLY)
                    for col, kind, required, non_empty in _ROW_RULES["datapoints"])


def parse_row(row, name: str = "datapoints", *, live: bool = False) -> dict:
    """One row of the schema file ``name`` given as a mapping (``csv.DictReader``'s
    text, or numbers: a live sensor stream), checked and converted field by field
    with the reader's rules: the dict the reader's Table.row would give (bool
    fields as 0, 1 or MISSING_BOOL).  Text goes through :func:`parse_cell`; a
    number must be of the column's kind; NaN or None is an empty field (and
    MISSING_BOOL in a bool column, as a Table row holds it).  Columns
    the schema does not know are ignored, as the reader ignores them.  Raises
    :class:`RowError` naming the first bad column.  ``live`` (datapoints only): a
    live person's row, whose RECORDING_ONLY columns may be left out or empty."""
    out = {}
    rules = _LIVE_RULES if live and name == "datapoints" else _ROW_RULES[name]
    for col, kind, required, non_empty in rules:
        try:
            value = row[col]
        except KeyError:
            if required:
                raise RowError(col, "required column missing") from None
            out[col] = _EMPTY[kind]
            continue
        vt = type(value)
        # the common live cases first: a float in a float column, an int flag in a bool column
        if vt is float and kind == "float" and -math.inf < value < math.inf:
            out[col] = value
            continue
        if vt is int and kind == "bool" and (value == 0 or value == 1):
            out[col] = value
            continue
        try:
            parsed = parse_cell(kind, value) if vt is str else _number_cell(kind, value)
        except ValueError as e:
            raise RowError(col, str(e)) from None
        if non_empty and (parsed == "" or (kind == "float" and math.isnan(parsed))):
            given = vt is str and value != ""  # the text "nan", as the reader says
            raise RowError(col, f"must be a finite number, found {show(value)}" if given
                           else "required value is empty")
        out[col] = parsed
    return out


_EMPTY = {"str": "", "float": math.nan, "int": 0, "bool": MISSING_BOOL}  # an optional column left out
