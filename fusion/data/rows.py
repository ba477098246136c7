"""Rows that do not come from a file: a participant's table, calibration and live
datapoints, handed over as mappings (``csv.DictReader``'s text, or numbers) by
anything that implements the participant protocol.

They are checked with the reader's rules: each field by
:func:`fusion.data.reader.parse_row` (the reader's cell parsing), a whole table by
:mod:`fusion.data.validate`'s checks, and a live request's rows one at a time by
:class:`RowStream` (the datapoints checks of the validator that a stream can
make as it goes: ids, ``t`` finite and not decreasing, a constant target, ids in
the scene).
"""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from fusion.data.dataset import Table
from fusion.data.parsed import ParsedTable, Problems
from fusion.data.reader import RowError, parse_row
from fusion.data.schema import COLUMNS, DatasetError
from fusion.data.validate import check_calibration, check_objects

_TABLE_CHECKS = {"objects": check_objects, "calibration": check_calibration}
_DTYPES = {"str": object, "float": np.float64, "int": np.int64, "bool": np.int8}


def row_columns(rows: list[Mapping], columns) -> dict[str, np.ndarray]:
    """The column arrays, in the schema's dtypes, of rows already parsed (dicts as
    :func:`~fusion.data.reader.parse_row` gives them) for a table's ``columns``
    (``schema.COLUMNS[name]``); empty arrays where there are no rows."""
    return {col: np.array([r[col] for r in rows], dtype=_DTYPES[kind]) if rows else np.zeros(0, _DTYPES[kind])
            for col, kind, _ in columns}


def check_rows(rows, name: str, source: str = "") -> Table:
    """The rows of one objects or calibration table (an iterable of mappings) as a
    :class:`Table`, after the reader's field checks and the validator's table
    checks.  Raises :class:`DatasetError` listing every problem as
    ``SOURCE:ROW: COLUMN: message`` (ROW counts from 1)."""
    if name not in _TABLE_CHECKS:
        raise ValueError(f"check_rows checks {', '.join(_TABLE_CHECKS)} rows, not {name!r}")
    file = source or name
    problems = Problems()
    parsed, lines = [], []
    for i, row in enumerate(rows):
        if not isinstance(row, Mapping):
            problems.add(file, i + 1, "-", f"expected a mapping of column to value, found {type(row).__name__}")
            continue
        try:
            parsed.append(parse_row(row, name))
            lines.append(i + 1)
        except RowError as e:
            problems.add(file, i + 1, e.column, e.message)
    columns = row_columns(parsed, COLUMNS[name])
    table = ParsedTable(file, name, columns, np.array(lines, np.int64), set(columns))
    _TABLE_CHECKS[name](table, problems)
    if problems:
        raise DatasetError(problems.lines())
    return Table(columns)


class RowStream:
    """Checks the datapoints rows of one live request, one at a time.

    ``check(row)`` returns the row as the reader would give it
    (:func:`~fusion.data.reader.parse_row`) or raises :class:`RowError` naming
    the column: a bad field, a ``participant_id`` or ``request_id`` that is not
    this request's, a ``t`` that is not finite or is before the previous row's,
    a ``target_id`` that changes, or an id that is not an object of the scene.
    """

    def __init__(self, participant_id: str, request_id: int, object_ids):
        self.participant_id = participant_id
        self.request_id = int(request_id)
        self.object_ids = frozenset(object_ids)
        self.last_t: float | None = None
        self._target: str | None = None

    def check(self, row) -> dict:
        if not isinstance(row, Mapping):
            raise RowError("-", f"expected a mapping of column to value (or None), found {type(row).__name__}")
        out = parse_row(row, "datapoints", live=True)  # a live person need not know target_id
        if out["participant_id"] != self.participant_id:
            raise RowError("participant_id", f"{out['participant_id']!r} is not this participant "
                                             f"({self.participant_id!r})")
        if out["request_id"] != self.request_id:
            raise RowError("request_id", f"{out['request_id']} is not this request ({self.request_id})")
        t = out["t"]
        if not math.isfinite(t):
            raise RowError("t", f"must be a finite number, found {t!r}")
        if self.last_t is not None and t < self.last_t:
            raise RowError("t", f"t decreases within the request: {t!r} after {self.last_t!r}")
        for col in ("target_id", "wizard_guess_id"):
            v = out[col]
            if v and v not in self.object_ids:
                raise RowError(col, f"{v!r} is not an object of participant {self.participant_id!r}'s scene")
        if self._target is not None and out["target_id"] != self._target:
            raise RowError("target_id", f"target_id changes within the request: {out['target_id']!r} after "
                                        f"{self._target!r}")
        self._target = out["target_id"]
        self.last_t = t
        return out
