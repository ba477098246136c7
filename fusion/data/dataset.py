"""Columnar in-memory dataset: numpy arrays per column plus per-request offsets."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Table:
    """Columns of equal length, in file row order.  ``extra`` keeps columns that
    the schema does not know (readers ignore them; kept for inspection)."""

    columns: dict[str, np.ndarray]

    def __post_init__(self):
        lengths = {len(v) for v in self.columns.values()}
        if len(lengths) > 1:
            raise ValueError(f"Table columns differ in length: {sorted(lengths)}")

    def __len__(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    def take(self, index) -> "Table":
        """Rows selected by an index array, slice or boolean mask."""
        return Table({k: v[index] for k, v in self.columns.items()})

    def row(self, i: int) -> dict:
        return {k: v[i].item() if hasattr(v[i], "item") else v[i] for k, v in self.columns.items()}

    def rows(self) -> list[dict]:
        """Every row as :meth:`row` gives it, in order."""
        return [self.row(i) for i in range(len(self))]

    def equals(self, other: "Table") -> bool:
        """Exact equality, NaN equal to NaN."""
        if set(self.columns) != set(other.columns):
            return False
        for k, a in self.columns.items():
            b = other.columns[k]
            if a.shape != b.shape or a.dtype.kind != b.dtype.kind:
                return False
            if a.dtype.kind == "f":
                if not np.array_equal(a, b, equal_nan=True):
                    return False
            elif not np.array_equal(a, b):
                return False
        return True


@dataclass
class RequestIndex:
    """Requests of ``datapoints`` in row order: request k spans rows
    ``offsets[k]:offsets[k+1]``."""

    participant_id: np.ndarray  # (R,) str
    request_id: np.ndarray  # (R,) int64
    offsets: np.ndarray  # (R+1,) int64

    @classmethod
    def from_columns(cls, participant_id: np.ndarray, request_id: np.ndarray) -> "RequestIndex":
        n = len(participant_id)
        if n == 0:
            return cls(np.array([], dtype=object), np.array([], dtype=np.int64), np.zeros(1, np.int64))
        change = np.ones(n, dtype=bool)
        change[1:] = (participant_id[1:] != participant_id[:-1]) | (request_id[1:] != request_id[:-1])
        starts = np.flatnonzero(change)
        offsets = np.append(starts, n).astype(np.int64)
        return cls(participant_id[starts].copy(), request_id[starts].astype(np.int64), offsets)

    def __len__(self) -> int:
        return len(self.request_id)

    @property
    def lengths(self) -> np.ndarray:
        return np.diff(self.offsets)

    def of_participant(self, pid: str) -> np.ndarray:
        """Indices (into this index) of a participant's requests, in performed order."""
        idx = np.flatnonzero(self.participant_id == pid)
        return idx[np.argsort(self.request_id[idx], kind="stable")]


@dataclass
class Dataset:
    meta: dict
    objects: Table
    datapoints: Table
    calibration: Table | None = None
    source: str = ""  # folder it was read from, for messages
    requests: RequestIndex = field(init=False)

    def __post_init__(self):
        self.requests = RequestIndex.from_columns(
            self.datapoints["participant_id"], self.datapoints["request_id"]
        )

    @property
    def participants(self) -> list[str]:
        """Participant ids in order of first appearance in datapoints."""
        seen = dict.fromkeys(self.requests.participant_id.tolist())
        return list(seen)

    def objects_of(self, pid: str) -> Table:
        return self.objects.take(self.objects["participant_id"] == pid)

    def request_rows(self, k: int) -> Table:
        a, b = self.requests.offsets[k], self.requests.offsets[k + 1]
        return self.datapoints.take(slice(a, b))

    def calibration_of(self, pid: str) -> Table | None:
        if self.calibration is None:
            return None
        sel = self.calibration["participant_id"] == pid
        return self.calibration.take(sel) if sel.any() else None

    def subset(self, participants) -> "Dataset":
        """A dataset restricted to some participants (rows keep their order)."""
        keep = set(participants)
        dp = np.array([p in keep for p in self.datapoints["participant_id"]], dtype=bool)
        ob = np.array([p in keep for p in self.objects["participant_id"]], dtype=bool)
        cal = None
        if self.calibration is not None:
            cm = np.array([p in keep for p in self.calibration["participant_id"]], dtype=bool)
            cal = self.calibration.take(cm)
        return Dataset(dict(self.meta), self.objects.take(ob), self.datapoints.take(dp), cal, self.source)

    def equals(self, other: "Dataset") -> bool:
        if self.meta != other.meta:
            return False
        if not (self.objects.equals(other.objects) and self.datapoints.equals(other.datapoints)):
            return False
        if (self.calibration is None) != (other.calibration is None):
            return False
        return self.calibration is None or self.calibration.equals(other.calibration)
