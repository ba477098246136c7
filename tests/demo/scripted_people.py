"""Participants written for the tests of the live loop (not the simulator): people
whose every row follows a script, so that the outcomes the script implies can be
stated in advance (tests/demo/test_interact.py); factories for the command-line
tests; and the simulator's people with their looks and points untied from their
speech (the null check)."""
from __future__ import annotations

import math
import os
from functools import lru_cache

import numpy as np

from demo.participants.reactive import ReactivePerson
from demo.participants.replay import ReplayParticipant
from demo.participants.simulation_config import SimulationConfig
from fusion.data.reader import read_dataset
from fusion.data.schema import DATAPOINT_COLUMNS, SENSOR_COLUMNS

DT = 0.25  # a row every 0.25 s
TIP = (-0.45, -0.15, 0.05)  # the right fingertip, above the table's near edge
REQUEST = "give me that one"  # no attribute word: the speech says nothing about the block
SPEECH_FROM, SPEECH_TO = 0.5, 1.5  # the request is said over this interval
ANSWER_AFTER = 0.5  # the answer comes this long after a preview ends
END_AFTER = 1.0  # ... and a confirmed request ends this long after the preview ends


class ScriptedPerson:
    """Says "give me that one" (no attribute word), never looks at anything the
    tracker sees (head lost) and points at nothing, until a preview is wrong: then,
    from ``ANSWER_AFTER`` after it ends, says "no" and points exactly at the target
    with the right hand (the geometric fallback: no calibration) until the request
    ends.  A right preview is answered "yes", and the request ends ``END_AFTER``
    after the preview.  After ``give_up_after`` wrong previews the person says
    "never mind" and ends the request instead.  ``point`` False: never points.

    The ``target_id`` and ``wizard_guess_id`` columns hold ``decoy`` (a block of the
    table that is not the target), so a loop that read them would be misled."""

    def __init__(self, objects: list[dict], participant_id: str = "s01", *, give_up_after: int = 99,
                 point: bool = True, decoy: str | None = None, columns: dict | None = None):
        self.participant_id = participant_id
        self.objects = [{k: v for k, v in o.items() if k != "participant_id"} for o in objects]
        self.calibration: list[dict] = []
        self.give_up_after, self.point, self.decoy = give_up_after, point, decoy
        self.columns = dict(columns or {})  # column -> value overrides (bad rows)
        self.shows: list[tuple[str, float, float]] = []

    def start(self, request_id: int, target_id: str) -> None:
        self.request_id, self.target = request_id, target_id
        self.k = 0
        self.text = ""
        self.wrong = 0
        self.pointing_from = math.inf
        self.answers: list[tuple[float, str]] = []  # (t, word) still to say
        self.end = math.inf
        self.shows = []

    def show(self, object_id: str, start: float, end: float) -> None:
        assert start >= self.k * DT - DT - 1e-9, "a preview may not start before the last row returned"
        self.shows.append((object_id, start, end))
        at = end + ANSWER_AFTER
        if object_id == self.target:
            self.answers.append((at, "yes"))
            self.end = end + END_AFTER
        else:
            self.wrong += 1
            if self.wrong >= self.give_up_after:
                self.answers.append((at, "never mind"))
                self.end = at + 0.5
            else:
                self.answers.append((at, "no"))
                if self.point:
                    self.pointing_from = min(self.pointing_from, at)

    def _words(self, t: float) -> tuple[str, bool]:
        words = REQUEST.split()
        if t < SPEECH_FROM:
            said = []
        else:
            n = min(len(words), int((t - SPEECH_FROM) / (SPEECH_TO - SPEECH_FROM) * len(words)) + 1)
            said = words[:n]
        speaking = SPEECH_FROM <= t <= SPEECH_TO
        for at, word in self.answers:
            if t >= at:
                said = said + [word]
            if at <= t < at + 0.5:
                speaking = True
        return " ".join(said), speaking

    def next_row(self) -> dict | None:
        t = round(self.k * DT, 6)
        if t > self.end or t > 200.0:
            return None
        self.k += 1
        text, speaking = self._words(t)
        row = {name: (math.nan if kind == "float" else "") for name, kind, _ in DATAPOINT_COLUMNS}
        target = next(o for o in self.objects if o["object_id"] == self.target)
        pointing = self.point and t >= self.pointing_from
        row.update(participant_id=self.participant_id, request_id=self.request_id, t=t, speaking=int(speaking),
                   speech_text=text, head_fixation=0, left_pointing=0, right_pointing=int(pointing),
                   target_id=self.decoy or self.target, wizard_guess_id=self.decoy or "")
        if pointing:
            d = (float(target["x"]) - TIP[0], float(target["y"]) - TIP[1], -TIP[2])
            norm = math.sqrt(sum(v * v for v in d))
            row.update({f"right_tip_{a}": v for a, v in zip("xyz", TIP)})
            row.update({f"right_dir_{a}": v / norm for a, v in zip("xyz", d)})
        row.update(self.columns.get(t, {}))
        return row


# Factories (MODULE:FUNCTION) for the command-line tests: the folder to replay is
# named by an environment variable, since the factory is imported by name.
REPLAY_ENV = "MRFETCH_TEST_REPLAY"


@lru_cache(maxsize=2)
def _recorded(folder: str):
    return read_dataset(folder)


def replayed(index: int, seed: int) -> ReplayParticipant:
    """Participant ``index`` of the dataset at $MRFETCH_TEST_REPLAY, replayed."""
    ds = _recorded(os.environ[REPLAY_ENV])
    return ReplayParticipant(ds, ds.participants[index])


def not_a_person(index: int, seed: int):
    return object()


class UntimedPerson:
    """A person whose looks and points are not timed to their speech: ``person``'s
    head and hand columns reach the rows ``delay`` seconds late (drawn per request,
    uniform in DELAY_S), so that every fixation and pointing gesture, intended or
    not, keeps its block, count and duration but falls outside the temporal prior's
    window around the word it was timed to (3 s before to 1 s after).  Speech and
    the reactions to previews are the person's own.  (The simulator removes the
    timing link only from finished recordings, ``null_check.untie``; a live person
    cannot, so this wraps one.)"""

    DELAY_S = (4.0, 10.0)

    def __init__(self, person, seed: int):
        self.person, self.seed = person, int(seed)
        self.participant_id, self.objects = person.participant_id, person.objects

    @property
    def calibration(self):
        return self.person.calibration

    @property
    def last_reaction(self):
        return getattr(self.person, "last_reaction", None)

    def targets(self, n: int):
        return self.person.targets(n)

    def start(self, request_id: int, target_id: str) -> None:
        rng = np.random.default_rng([self.seed, int(request_id), 0xD1A7])
        self.delay = float(rng.uniform(*self.DELAY_S))
        self.sensors: list[tuple[float, dict]] = []
        self.current = {name: (math.nan if kind == "float" else "") for name, kind in SENSOR_COLUMNS}
        self.person.start(request_id, target_id)

    def next_row(self):
        row = self.person.next_row()
        if row is None:
            return None
        t = float(row["t"])
        self.sensors.append((t, {name: row[name] for name, _ in SENSOR_COLUMNS}))
        while self.sensors and self.sensors[0][0] <= t - self.delay:
            self.current = self.sensors.pop(0)[1]
        return {**row, **self.current}

    def show(self, object_id: str, start: float, end: float) -> None:
        self.person.show(object_id, start, end)


def untimed(index: int, seed: int) -> UntimedPerson:
    """The simulator's person ``index`` with the timing link removed live (UntimedPerson)."""
    return UntimedPerson(ReactivePerson(index, seed, SimulationConfig(timing_link=False)), seed)


class PointingPerson(ScriptedPerson):
    """A ScriptedPerson who points at the target with the right hand from the start:
    the robot commits soon after "give me that one" begins (a short request)."""

    def start(self, request_id: int, target_id: str) -> None:
        super().start(request_id, target_id)
        self.pointing_from = 0.0


# The participant_id a factory's person takes where this is set: LSL finds streams
# machine-wide, so a test gives its person an id no other run on the machine uses.
PERSON_ID_ENV = "MRFETCH_TEST_PERSON_ID"


def pointing(index: int, seed: int) -> PointingPerson:
    """A PointingPerson at the table of participant ``index`` of $MRFETCH_TEST_REPLAY,
    named $MRFETCH_TEST_PERSON_ID where set."""
    ds = _recorded(os.environ[REPLAY_ENV])
    pid = ds.participants[index]
    tab = ds.objects_of(pid)
    return PointingPerson([tab.row(i) for i in range(len(tab))], participant_id=os.environ.get(PERSON_ID_ENV, pid))


def scripted(index: int, seed: int) -> ScriptedPerson:
    """A ScriptedPerson at the table of participant ``index`` of $MRFETCH_TEST_REPLAY."""
    ds = _recorded(os.environ[REPLAY_ENV])
    pid = ds.participants[index]
    tab = ds.objects_of(pid)
    return ScriptedPerson([tab.row(i) for i in range(len(tab))], participant_id=pid)
