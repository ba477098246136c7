"""The headset stand-in (``mrfetch stream``): any participant published as a
person's ``mrfetch-live/1`` streams, in real time, reacting to the robot.

Each row of ``person.next_row()`` is pushed, at its request time, as one sample of
the head and both hand streams (all three with the same timestamp, request start
+ t: a headset that samples its trackers together) and a speech sample before
them (with every row, not only at a change as the spec requires at least: the
robot then waits for it as for the trackers, and never makes a row of the
trackers without the words said at the same time).  The robot's ``guess`` events are
shown to the person (``show``) as they arrive; a person that can say when its
next row is due (``next_time()``, as the simulated people can) is asked for the
row only then, so a preview that comes first is shown before it, as ``interact``
would.  The session stream carries the requests (``request_start`` with the
target, ``feedback`` where the person has an ``answer()``, ``request_end`` with
the person's reason, ``session_end``) and the scene and calibration in ``desc``.
"""
from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from demo.live import lsl
from fusion.data.live_streams import (
    HEAD,
    LEFT,
    RIGHT,
    ROBOT,
    SESSION,
    SPEECH,
    row_samples,
)

SETTLE_S = 2.0  # after the robot stream appears: the robot's inlets settle (the spec: "a few seconds")


@dataclass
class SeenRequest:
    """A request as the person saw it."""

    request_id: int
    target_id: str
    reason: str = ""
    guesses: list = field(default_factory=list)  # (object_id, start, end)
    handed_over: str = ""
    end_t: float = math.nan
    refused: list = field(default_factory=list)

    def line(self) -> str:
        shown = ", ".join(g[0] for g in self.guesses) or "none"
        got = f", handed {self.handed_over}" if self.handed_over else ""
        return (f"request {self.request_id}: asked for {self.target_id}, saw {len(self.guesses)} guess(es) "
                f"[{shown}], {self.reason} at t={self.end_t:.2f} s{got}")


def _plain(v):
    return v.item() if hasattr(v, "item") else v


class Headset:
    """Publishes ``person`` (a Participant) on its streams; :meth:`run` plays the requests.

    ``rate``: the nominal rate declared on the head and hand streams (0: irregular).
    ``say``: one line per request as the person saw it (None: print)."""

    def __init__(self, person, *, rate: float = 0.0, say: Callable[[str], None] | None = None):
        self.person = person
        pid = person.participant_id
        objects = [{k: _plain(v) for k, v in o.items() if k != "participant_id"} for o in person.objects]
        calibration = [{k: _plain(v) for k, v in r.items() if k != "participant_id"}
                       for r in (person.calibration or [])]
        desc = {"scene": json.dumps(objects), "calibration": json.dumps(calibration)}
        self.outlets = {s: lsl.outlet(s, pid, rate=rate if s in (HEAD, LEFT, RIGHT) else 0.0)
                        for s in (HEAD, LEFT, RIGHT, SPEECH)}
        self.outlets[SESSION] = lsl.outlet(SESSION, pid, desc=desc)
        self.say = say or print
        self.robot = None
        self.events: list[dict] = []
        self._answered = 0
        self.stopped = threading.Event()  # stop(): the person leaves, mid-request if need be

    def wait_for_robot(self, wait_s: float = 30.0, settle_s: float = SETTLE_S) -> bool:
        """Waits for the robot's stream of this participant and connects to it; True when found."""
        found, missing = lsl.resolve(self.person.participant_id, (ROBOT,), wait_s)
        if missing:
            return False
        self.robot = lsl.open_inlet(found[ROBOT])
        time.sleep(settle_s)
        return True

    def _session(self, doc: dict, ts: float = 0.0) -> None:
        if SESSION in self.outlets:  # (a test may take a stream away)
            lsl.push_json(self.outlets[SESSION], doc, ts)

    def _robot_events(self, until: float, seen: SeenRequest, last_t: float, t0: float) -> None:
        """Handles the robot's events until LSL time ``until`` (now, at least once)."""
        while True:
            left = until - lsl.local_clock()
            try:
                sample, _ = self.robot.pull_sample(timeout=max(0.0, min(left, 0.05))) if self.robot else (None, 0)
            except lsl.LostError:
                self.robot = None
                sample = None
            if sample is None and self.robot is None and left > 0:
                time.sleep(left)
            if sample is not None:
                try:
                    doc = json.loads(sample[0])
                except ValueError:
                    doc = {}
                self.events.append(doc)
                if doc.get("request_id") == seen.request_id:
                    if doc.get("event") == "guess":
                        start = max(float(doc["preview_start"]), last_t)  # never before a row already sent
                        end = max(float(doc["preview_end"]), start)
                        try:
                            self.person.show(doc["object_id"], start, end)
                            seen.guesses.append((doc["object_id"], start, end))
                        except ValueError as exc:
                            seen.refused.append(str(exc))
                        self._feedback(seen)
                    elif doc.get("event") == "handover":
                        seen.handed_over = doc.get("object_id", "")
            if lsl.local_clock() >= until:
                return

    def _feedback(self, seen: SeenRequest) -> None:
        """The person's explicit answer (``answer()``, where they have one) to the guess
        shown last, sent once as a ``feedback`` sample as soon as it is known: at once
        (a button pressed on seeing it) or at a later row (a replayed person answers
        from the first row at or after the preview's start)."""
        answer = getattr(self.person, "answer", None)
        if not callable(answer) or self._answered >= len(seen.guesses):
            return
        said = answer()
        if said in ("yes", "no"):
            self._session({"event": "feedback", "answer": said})
            self._answered = len(seen.guesses)

    def request(self, request_id: int, target_id: str) -> SeenRequest:
        """One request, in real time; returns what the person saw."""
        person = self.person
        person.start(request_id, target_id)
        seen = SeenRequest(int(request_id), target_id)
        self._answered = 0  # guesses of this request answered with feedback
        t0 = lsl.local_clock()
        self._session({"event": "request_start", "request_id": int(request_id), "target_id": target_id}, t0)
        next_time = getattr(person, "next_time", None)
        last_t = 0.0
        while not self.stopped.is_set():
            if callable(next_time):
                due = next_time()
                if due is not None:
                    self._robot_events(t0 + float(due), seen, last_t, t0)
            row = person.next_row()
            if row is None:
                break
            t = float(row["t"])
            self._robot_events(t0 + t, seen, t, t0)  # a preview now may not start before this row
            samples = row_samples(row)
            ts = t0 + t
            if SPEECH in self.outlets:  # with every row (not only at changes): the robot can wait for it
                self.outlets[SPEECH].push_sample(samples[SPEECH], ts)
            for s in (LEFT, RIGHT, HEAD):
                if s in self.outlets:
                    self.outlets[s].push_sample(samples[s], ts)
            last_t = t
            self._feedback(seen)
        outcome = getattr(person, "outcome", None)
        if outcome not in ("confirmed", "gave_up"):
            outcome = "confirmed" if seen.guesses and seen.guesses[-1][0] == target_id else "gave_up"
        seen.reason, seen.end_t = outcome, last_t
        self._session({"event": "request_end", "reason": outcome}, t0 + last_t)
        if outcome == "confirmed":  # the handover comes after the robot's execution
            self._robot_events(lsl.local_clock() + 1.0, seen, last_t, t0)
        return seen

    def run(self, targets, *, first_request: int = 0) -> list[SeenRequest]:
        out = []
        for k, target in enumerate(targets):
            if self.stopped.is_set():
                break
            seen = self.request(first_request + k, target)
            self.say(seen.line())
            out.append(seen)
        self._session({"event": "session_end"})
        time.sleep(0.5)  # let the last samples leave before the outlets go
        return out

    def stop(self) -> None:
        self.stopped.set()

    def close(self) -> None:
        self.outlets.clear()
        self.robot = None
