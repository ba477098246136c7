"""Column declarations of ``mrfetch-dataset/1`` (docs/dataset.md), as data.

Kinds: ``str`` (object array of Python str, '' = missing), ``float`` (float64,
NaN = missing), ``int`` (int64, never missing), ``bool`` (int8: 0, 1, or
MISSING_BOOL = -1 for an empty field).
"""
from __future__ import annotations

SCHEMA = "mrfetch-dataset/1"
MISSING_BOOL = -1

FILES = ("objects", "datapoints", "calibration")
REQUIRED_FILES = ("objects", "datapoints")

_HAND = []
for _side in ("left", "right"):
    _HAND += [(f"{_side}_tip_{a}", "float") for a in "xyz"]
    _HAND += [(f"{_side}_dir_{a}", "float") for a in "xyz"]
    _HAND += [(f"{_side}_pointing", "bool")]

SENSOR_COLUMNS: list[tuple[str, str]] = (
    [(f"head_{a}", "float") for a in "xyz"]
    + [("head_roll", "float"), ("head_pitch", "float"), ("head_yaw", "float"), ("head_fixation", "bool")]
    + _HAND
)

# (column, kind, required)
OBJECT_COLUMNS: list[tuple[str, str, bool]] = [
    ("participant_id", "str", True),
    ("object_id", "str", True),
    ("x", "float", True),
    ("y", "float", True),
    ("z", "float", True),
    ("colour", "str", True),
    ("shape", "str", True),
    ("size", "str", True),
    ("yaw", "float", False),
]

DATAPOINT_COLUMNS: list[tuple[str, str, bool]] = (
    [("participant_id", "str", True), ("request_id", "int", True), ("t", "float", True)]
    + [(name, kind, True) for name, kind in SENSOR_COLUMNS]
    + [
        ("speaking", "bool", True),
        ("speech_text", "str", True),
        ("target_id", "str", True),
        ("wizard_guess_id", "str", True),
    ]
)

CALIBRATION_COLUMNS: list[tuple[str, str, bool]] = (
    [
        ("participant_id", "str", True),
        ("modality", "str", True),
        ("point_id", "str", True),
        ("point_x", "float", True),
        ("point_y", "float", True),
        ("t", "float", True),
    ]
    + [(name, kind, True) for name, kind in SENSOR_COLUMNS]
)

COLUMNS = {"objects": OBJECT_COLUMNS, "datapoints": DATAPOINT_COLUMNS, "calibration": CALIBRATION_COLUMNS}
CALIBRATION_MODALITIES = ("head", "left", "right")


class DatasetError(ValueError):
    """Bad dataset input.  ``problems`` holds one ``FILE:LINE: COLUMN: message``
    string per problem found (LINE is the 1-based line in the file, the header
    being line 1; 0 when the problem concerns the whole file)."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        head = self.problems[0] if self.problems else "invalid dataset"
        more = f" (and {len(self.problems) - 1} more problems)" if len(self.problems) > 1 else ""
        super().__init__(head + more)


def row_value(value) -> float:
    """One numeric field of a datapoints row as a live filter receives it (a value of
    :meth:`~fusion.data.dataset.Table.row`, or text from a sensor stream): NaN when
    empty ('' or None), as the reader's float columns."""
    if value is None or value == "":
        return float("nan")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"expected a number or an empty field, found {value!r}") from None


def row_flag(value) -> bool:
    """One 0/1 field of a datapoints row (``head_fixation``, ``*_pointing``,
    ``speaking``): set only when it is 1; 0, empty and MISSING_BOOL are not set."""
    return row_value(value) == 1.0


# Columns whose every value must be present (an empty field is an error); the
# others may be empty: a sensor NaN is a tracking loss, an empty bool is unknown.
NON_EMPTY: dict[str, frozenset[str]] = {
    "objects": frozenset({"participant_id", "object_id", "x", "y", "z", "colour", "shape", "size"}),
    "datapoints": frozenset({"participant_id", "request_id", "t", "target_id"}),
    "calibration": frozenset({"participant_id", "modality", "point_id", "point_x", "point_y", "t"}),
}
