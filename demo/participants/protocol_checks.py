"""Checking what a participant hands over, with the dataset reader's rules: one
home for the rules every command that runs people applies (``mrfetch interact``'s
live loop, demo/loop/interactive.py, and ``mrfetch simulate --person-model``'s
protocol wizard, demo/participants/protocol_wizard.py).

A person from a factory must have the protocol's members (:func:`make_person`);
their table and calibration are checked as objects.csv and calibration.csv would
be (:func:`person_objects`, :func:`person_calibration_table`), and each row of a
request as datapoints.csv would be (:func:`check_row`); every error is a
:class:`ParticipantError` naming the participant, the request, the row's t and
the column."""
from __future__ import annotations

from collections.abc import Mapping
from inspect import getattr_static

from demo.participants.protocol import Participant
from fusion.data.dataset import Table
from fusion.data.reader import RowError
from fusion.data.rows import RowStream, check_rows
from fusion.data.schema import DatasetError
from robot_assets import catalog

CATALOGUE = {"colour": catalog.COLOURS, "shape": catalog.SHAPES, "size": catalog.SIZES}  # what a block may be
MAX_REQUEST_S = 900.0  # default: a request whose rows go on past this request time is an error
PROTOCOL_MEMBERS = tuple(Participant.__annotations__) + ("start", "next_row", "show")
_MISSING = object()


class ParticipantError(ValueError):
    """A participant broke the protocol or handed over a bad row; the message names
    the participant, the request, the row's t and the column."""


def make_person(factory, index: int, seed: int, spec: str = ""):
    """``factory(index, seed)``, checked to implement the protocol."""
    name = spec or getattr(factory, "__name__", "the factory")
    try:
        person = factory(index, seed)
    except Exception as exc:
        raise ParticipantError(f"{name}({index}, {seed}) failed: {type(exc).__name__}: {exc}") from exc
    # Looked up statically: isinstance(person, Participant) would evaluate every
    # attribute, and a person's calibration may be a property that builds thousands of rows.
    missing = [a for a in PROTOCOL_MEMBERS if getattr_static(person, a, _MISSING) is _MISSING]
    if missing:
        raise ParticipantError(f"{name}({index}, {seed}) returned a {type(person).__name__}, not a Participant "
                               f"(missing: {', '.join(missing)}; see demo/participants/protocol.py)")
    return person


def show_preview(person, request_id, t, object_id: str, start: float, end: float) -> str:
    """``person.show(object_id, start, end)`` at the row of time ``t``: "" when shown, a
    description of the refusal when the person refuses it (ValueError, e.g. a preview
    that starts after they have finished the request).  Any other exception is a fault
    in the participant's code: ParticipantError naming where, the original chained,
    rather than carrying on as if the preview had been refused."""
    call = f"show({object_id!r}, {start:g}, {end:g})"
    try:
        person.show(object_id, start, end)
    except ValueError as exc:
        return f"{call} failed: {type(exc).__name__}: {exc}"
    except Exception as exc:
        raise ParticipantError(f"{where(person, request_id, t)}: {call} raised {type(exc).__name__}: {exc} "
                               "(a participant refuses a preview with ValueError)") from exc
    return ""


def where(person, request_id=None, t=None) -> str:
    """'participant P, request R, t=T' (the parts that are known), for error messages."""
    pid = getattr(person, "participant_id", "?")
    parts = [f"participant {pid}"]
    if request_id is not None:
        parts.append(f"request {request_id}")
    if t is not None:
        parts.append(f"t={t}")
    return ", ".join(parts)


def person_objects(person) -> list[dict]:
    """The person's table, checked as objects.csv would be (participant_id filled in
    where the rows leave it out); ParticipantError naming the row and column."""
    pid = getattr(person, "participant_id", None)
    if not isinstance(pid, str) or not pid:
        raise ParticipantError(f"a participant needs a participant_id (a non-empty str), got {pid!r}")
    objects = getattr(person, "objects", None)
    if not isinstance(objects, (list, tuple)) or not objects:
        raise ParticipantError(f"participant {pid}: objects must be a non-empty list of objects.csv rows")
    rows = [{"participant_id": pid, **o} if isinstance(o, Mapping) else o for o in objects]
    try:
        table = check_rows(rows, "objects", f"participant {pid} objects")
    except DatasetError as exc:
        raise ParticipantError("; ".join(exc.problems)) from None
    if set(table["participant_id"].tolist()) != {pid}:
        raise ParticipantError(f"participant {pid}: objects rows name another participant: "
                               f"{sorted(set(table['participant_id'].tolist()) - {pid})}")
    rows = [table.row(i) for i in range(len(table))]
    # The robot plans and renders catalogue blocks only (robot_assets.catalog).
    bad = [f"participant {pid} objects:{i + 2}: block {r['object_id']}: {field}: {r[field]!r} is not in the robot's "
           f"block catalogue ({', '.join(values)})"
           for i, r in enumerate(rows) for field, values in CATALOGUE.items() if r[field] not in values]
    if bad:
        raise ParticipantError("; ".join(bad[:5]) + (f" (and {len(bad) - 5} more)" if len(bad) > 5 else ""))
    return rows


def person_calibration_table(person) -> Table | None:
    """The person's calibration rows, checked as calibration.csv would be, as a
    Table (None: no rows); ParticipantError naming the row and column."""
    pid = person.participant_id
    rows = getattr(person, "calibration", None)
    if rows is None:
        rows = []
    if not isinstance(rows, (list, tuple)):
        raise ParticipantError(f"participant {pid}: calibration must be a list of calibration.csv rows")
    if not rows:
        return None
    try:
        return check_rows(rows, "calibration", f"participant {pid} calibration")
    except DatasetError as exc:
        raise ParticipantError("; ".join(exc.problems[:5])) from None


def check_row(stream: RowStream, person, request_id: int, raw, max_request_s: float, note: str = "") -> dict:
    """One row from ``person.next_row()``, checked as the dataset reader would
    (``stream``: this request's :class:`RowStream`) and refused past
    ``max_request_s`` of request time; ParticipantError naming the participant,
    the request, the row's t and the column (``note`` is added to the latter)."""
    try:
        row = stream.check(raw)
    except RowError as exc:
        t_raw = raw.get("t") if isinstance(raw, Mapping) else None
        raise ParticipantError(f"{where(person, request_id, t_raw)}: column {exc.column}: {exc.message}") from None
    t = row["t"]
    if t > max_request_s:
        raise ParticipantError(f"{where(person, request_id, t)}: the request goes on past "
                               f"{max_request_s:g} s; next_row must return None once the person is done" + note)
    return row


def words_after(before: str, text: str) -> str:
    """What a recognised ``text`` adds to an earlier hypothesis ``before``: its
    words after that prefix or, where the recogniser revised a word of ``before``
    (a hypothesis is revised word for word), its words past as many words as
    ``before`` had."""
    if text.startswith(before):
        return text[len(before):].strip()
    return " ".join(text.split()[len(before.split()):])
