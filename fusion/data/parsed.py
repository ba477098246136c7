"""What reading a ``mrfetch-dataset/1`` folder produces before it becomes a Dataset:
the problems found so far and each file's parsed columns.  Shared by the reader
(:mod:`fusion.data.reader`), which fills them, and the cross-row checks
(:mod:`fusion.data.validate`), which read them."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MAX_PROBLEMS_PER_FILE = 50
_KEEP_PROBLEMS = 20000  # problems stored per file before only counting (sorted, then cut to the cap)


class Problems:
    """Collects ``FILE:LINE: COLUMN: message`` problems (``FILE:row N: ...`` for a
    Parquet file's data row N); :meth:`lines` sorts them
    by file order then line and cuts each file to ``cap`` with a ``... N more`` line."""

    def __init__(self, cap: int = MAX_PROBLEMS_PER_FILE):
        self.cap = cap
        self._items: dict[str, list[tuple[int, int, str, str]]] = {}
        self._counts: dict[str, int] = {}
        self._seq = 0

    def add(self, file: str, line: int, column: str, message: str) -> None:
        n = self._counts.get(file, 0)
        self._counts[file] = n + 1
        if n < _KEEP_PROBLEMS:
            self._seq += 1
            self._items.setdefault(file, []).append((int(line), self._seq, column, message))

    def __bool__(self) -> bool:
        return bool(self._counts)

    def count(self, file: str | None = None) -> int:
        return sum(self._counts.values()) if file is None else self._counts.get(file, 0)

    def lines(self) -> list[str]:
        out = []
        for file, items in self._items.items():
            items = sorted(items)
            where = "row " if file.endswith(".parquet") else ""  # Parquet has rows, not lines
            for line, _, column, message in items[: self.cap]:
                out.append(f"{file}:{where if line else ''}{line}: {column}: {message}")
            more = self._counts[file] - min(self.cap, len(items))
            if more > 0:
                out.append(f"{file}:0: -: ... {more} more problems in this file")
        return out


@dataclass
class ParsedTable:
    """One CSV file after parsing: schema columns (bad values replaced by
    missing markers), the physical line each row starts on, and per-column masks
    of values that failed conversion (so cross-checks do not report them twice)."""

    file: str  # name as shown in problems, e.g. "datapoints.csv.gz"
    name: str  # schema name, e.g. "datapoints"
    columns: dict[str, np.ndarray]
    lines: np.ndarray  # (n,) int64 physical start line of each row
    present: set[str]  # schema columns found in the header
    bad: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.lines)

    def ok(self, column: str) -> np.ndarray:
        """Mask of rows whose value in ``column`` converted cleanly."""
        bad = self.bad.get(column)
        return np.ones(len(self), bool) if bad is None else ~bad
