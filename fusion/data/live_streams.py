"""The streams of ``mrfetch-live/1`` (/work/shared/spec/live-v1.md, docs/live.md) as
data, and the one rule that turns their samples into datapoints rows.

No transport here (that is pylsl's, in demo/live/): the stream types and channel
labels, a row split into the samples of the person's streams
(:func:`row_samples`), the session stream's JSON samples checked
(:func:`parse_session_sample`), and :class:`RowMerger`, which holds the latest
value of every stream and makes a request's rows.  Both the live robot
(demo/live/participant.py) and the XDF importer (fusion/data/xdf.py) merge with
it, so a recording and its XDF give the same rows.

The merge rule (the spec's "Time"): a request's rows are the union of its
streams' samples in timestamp order; samples with the same timestamp (within
SAME_TIME_S, a clock correction's rounding) make one row (a headset that samples
its trackers together sends them so); each row holds the
latest value of every stream, and a stream not yet heard from is a tracking loss.
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping

from fusion.data.dataset import Dataset, Table
from fusion.data.reader import RowError, parse_row
from fusion.data.rows import check_rows, row_columns
from fusion.data.schema import COLUMNS, MISSING_BOOL, SCHEMA, DatasetError

LIVE_SCHEMA = "mrfetch-live/1"

HEAD, LEFT, RIGHT, SPEECH, SESSION, ROBOT = ("mrfetch.head", "mrfetch.left", "mrfetch.right", "mrfetch.speech",
                                             "mrfetch.session", "mrfetch.robot")
SENSOR_STREAMS = (HEAD, LEFT, RIGHT)  # numeric, one sample a tracker reading
PERSON_STREAMS = (HEAD, LEFT, RIGHT, SPEECH, SESSION)
_HAND_CHANNELS = ("tip_x", "tip_y", "tip_z", "dir_x", "dir_y", "dir_z", "pointing")

# stream type -> its channel labels, in channel order (the spec's table)
CHANNELS: dict[str, tuple[str, ...]] = {
    HEAD: ("head_x", "head_y", "head_z", "head_roll", "head_pitch", "head_yaw", "head_fixation"),
    LEFT: _HAND_CHANNELS,
    RIGHT: _HAND_CHANNELS,
    SPEECH: ("speaking", "speech_text"),
    SESSION: ("event",),
    ROBOT: ("event",),
}
# stream type -> the datapoints columns its channels fill, in channel order
COLUMNS_OF: dict[str, tuple[str, ...]] = {
    HEAD: CHANNELS[HEAD],
    LEFT: tuple(f"left_{c}" for c in _HAND_CHANNELS),
    RIGHT: tuple(f"right_{c}" for c in _HAND_CHANNELS),
    SPEECH: CHANNELS[SPEECH],
}
FLAG_COLUMNS = frozenset({"head_fixation", "left_pointing", "right_pointing"})

SESSION_EVENTS = ("request_start", "feedback", "request_end", "session_end")
ANSWERS = ("yes", "no")
END_REASONS = ("confirmed", "gave_up")
ROBOT_EVENTS = ("belief", "guess", "exclude", "handover", "error")
BELIEF_TOP = 5  # objects in a belief event
BELIEF_MAX_HZ = 10.0  # belief events a second, at most
T_DECIMALS = 6  # request time to the microsecond: (start + t) - start gives t back within rounding
SAME_TIME_S = 1e-6  # samples this close are one row (a clock correction's rounding, not a new reading)


def _number(value) -> float:
    """A sensor value as a sample holds it: a float, NaN for a loss ('' / None / NaN / MISSING_BOOL)."""
    if value is None or value == "":
        return math.nan
    v = float(value)
    return v


def row_samples(row: Mapping) -> dict[str, list]:
    """A datapoints row (names as in the dataset, values as text or numbers) as one
    sample of each of the person's sensor streams: {stream type: values in channel
    order}.  Flags are 0.0/1.0 (NaN when not tracked, including MISSING_BOOL), speech
    is the strings ``"0"``/``"1"`` and the text."""
    out: dict[str, list] = {}
    for stream in SENSOR_STREAMS:
        values = []
        for col in COLUMNS_OF[stream]:
            v = _number(row.get(col))
            if col in FLAG_COLUMNS and v == MISSING_BOOL:
                v = math.nan
            values.append(v)
        out[stream] = values
    speaking = _number(row.get("speaking"))
    out[SPEECH] = ["1" if speaking == 1.0 else "0", str(row.get("speech_text") or "")]
    return out


class SessionSampleError(ValueError):
    """A session sample that is not one of the spec's JSON objects."""


def parse_session_sample(text) -> dict:
    """One ``mrfetch.session`` sample checked: a dict with ``event`` one of
    SESSION_EVENTS and its fields (request_start: an int ``request_id`` >= 0 and an
    optional str ``target_id``; feedback: ``answer`` "yes"/"no"; request_end:
    ``reason`` "confirmed"/"gave_up").  SessionSampleError saying what is wrong."""
    try:
        doc = json.loads(text)
    except (TypeError, ValueError) as exc:
        raise SessionSampleError(f"not JSON ({exc}): {str(text)[:60]!r}") from None
    if not isinstance(doc, dict):
        raise SessionSampleError(f"expected a JSON object, found {type(doc).__name__}: {str(text)[:60]!r}")
    event = doc.get("event")
    if event not in SESSION_EVENTS:
        raise SessionSampleError(f"event must be one of {', '.join(SESSION_EVENTS)}, found {event!r}")
    if event == "request_start":
        rid = doc.get("request_id")
        if isinstance(rid, bool) or not isinstance(rid, int) or rid < 0:
            raise SessionSampleError(f"request_start: request_id must be an integer >= 0, found {rid!r}")
        target = doc.get("target_id")
        if target is not None and (not isinstance(target, str) or not target):
            raise SessionSampleError(f"request_start: target_id must be a non-empty string, found {target!r}")
    elif event == "feedback" and doc.get("answer") not in ANSWERS:
        raise SessionSampleError(f"feedback: answer must be 'yes' or 'no', found {doc.get('answer')!r}")
    elif event == "request_end" and doc.get("reason") not in END_REASONS:
        raise SessionSampleError(f"request_end: reason must be 'confirmed' or 'gave_up', found {doc.get('reason')!r}")
    return doc


def parse_desc_rows(text, what: str) -> list[dict]:
    """``desc/scene`` or ``desc/calibration``: a JSON list of objects (rows); ValueError naming ``what``."""
    try:
        rows = json.loads(text) if text else []
    except ValueError as exc:
        raise ValueError(f"{what}: not JSON ({exc})") from None
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise ValueError(f"{what}: expected a JSON list of objects (rows)")
    return rows


class RowMerger:
    """The latest value of every stream, and the rows of one request.

    ``update(stream, values)`` takes one sample (values in channel order; numbers
    may be NaN); ``row(t)`` is the datapoints row of request time ``t`` holding
    the latest value of every stream (never heard from: a loss).  ``begin`` starts
    a request (the latest values carry over: the person is still where they were)."""

    def __init__(self, participant_id: str):
        self.participant_id = participant_id
        self.values: dict[str, object] = {}
        for stream in SENSOR_STREAMS:
            self.values.update(dict.fromkeys(COLUMNS_OF[stream], math.nan))
        self.values.update(speaking=math.nan, speech_text="")
        self.request_id = -1
        self.target_id = ""
        self.forget()

    def forget(self, stream: str | None = None) -> None:
        """The stream (None: every sensor stream) is lost: its values become losses."""
        for s in (SENSOR_STREAMS if stream is None else (stream,)):
            if s in SENSOR_STREAMS:
                self.values.update(dict.fromkeys(COLUMNS_OF[s], math.nan))

    def begin(self, request_id: int, target_id: str = "") -> None:
        self.request_id, self.target_id = int(request_id), target_id or ""

    def update(self, stream: str, values) -> None:
        cols = COLUMNS_OF[stream]
        if len(values) != len(cols):
            raise ValueError(f"{stream}: expected {len(cols)} channels, found {len(values)}")
        if stream == SPEECH:
            speaking, text = values
            self.values["speaking"] = 1 if str(speaking) == "1" else 0
            self.values["speech_text"] = str(text)
        else:
            for c, v in zip(cols, values):
                self.values[c] = float(v)

    def row(self, t: float) -> dict:
        return {"participant_id": self.participant_id, "request_id": self.request_id, "t": float(t),
                **self.values, "target_id": self.target_id, "wizard_guess_id": ""}


def merge_samples(samples, merger: RowMerger, t0: float) -> list[dict]:
    """A request's rows from its samples, offline (an XDF file): ``samples`` are
    (timestamp, stream type, values) in timestamp order, ``t0`` the request's start;
    one row per distinct timestamp (see the module docstring), at t = timestamp - t0."""
    rows: list[dict] = []
    pending_ts = None
    for ts, stream, values in samples:
        if pending_ts is not None and ts - pending_ts > SAME_TIME_S:
            rows.append(merger.row(round(pending_ts - t0, T_DECIMALS)))
        merger.update(stream, values)
        if pending_ts is None or ts - pending_ts > SAME_TIME_S:
            pending_ts = ts
    if pending_ts is not None:
        rows.append(merger.row(round(pending_ts - t0, T_DECIMALS)))
    return rows


def label_rows(rows: list[dict], target_id: str, guesses) -> list[dict]:
    """A request's rows as recorded: ``target_id`` (the request_start's, or the block
    handed over) and ``wizard_guess_id``, the robot's guess whose preview has started
    by the row's t (``guesses``: (preview_start, object_id) in commit order)."""
    guesses = sorted(guesses, key=lambda g: g[0])
    out, k, current = [], 0, ""
    for row in rows:
        while k < len(guesses) and guesses[k][0] <= row["t"]:
            current = guesses[k][1]
            k += 1
        out.append({**row, "target_id": target_id, "wizard_guess_id": current})
    return out


def live_dataset(participant_id: str, objects, calibration, rows, sampling, source: str = "") -> Dataset:
    """A live session (or an XDF file) as a ``mrfetch-dataset/1`` Dataset: the scene
    and calibration rows (``desc/scene``, ``desc/calibration``) and the labelled rows
    (:func:`label_rows`), each checked with the reader's rules (DatasetError or
    RowError naming the row and column); ``sampling`` the head stream's nominal
    rate (Hz) or "event"."""
    objects = [{"participant_id": participant_id, **o} for o in objects]
    obj = check_rows(objects, "objects", f"{source or participant_id} desc/scene")
    cal = None
    if calibration:
        cal = check_rows([{"participant_id": participant_id, **r} for r in calibration], "calibration",
                         f"{source or participant_id} desc/calibration")
    parsed = []
    for i, r in enumerate(rows):
        try:
            parsed.append(parse_row(r, "datapoints"))
        except RowError as exc:
            raise DatasetError([f"{source or participant_id}: request {r.get('request_id')} row {i + 1} "
                                f"(t={r.get('t')}): {exc.column}: {exc.message}"]) from None
    dp = Table(row_columns(parsed, COLUMNS["datapoints"]))
    meta = {"schema": SCHEMA, "sampling": sampling, "source": source or LIVE_SCHEMA}
    return Dataset(meta, obj, dp, cal, source)
