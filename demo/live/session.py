"""``mrfetch live``: one live person's session through the request loop of ``interact``.

:func:`connect` finds the person's five streams (``desc/participant``), opens
inlets on them and reads the scene and calibration from the session stream's
``desc``; only then is the robot's stream created (:class:`~demo.live.robot.RobotEvents`).
:func:`run_session` then waits for each ``request_start`` and runs the request
with :func:`demo.loop.interactive.run_request` (the same loop as ``interact``),
the live participant giving the rows and the answer; the loop's observer
publishes ``belief``, ``guess`` and ``exclude``, the session ``handover``.  Each
finished request is added to the recording (written whole, atomically, after
every request, so a lost stream or Ctrl-C keeps what was recorded).  Other
observers (a viewer: :class:`LiveObserver`) are called from their own thread,
off the loop's.
"""
from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from demo.live import lsl
from demo.live.clock import ClockKeeper
from demo.live.participant import HOLD_S, LiveParticipant
from demo.live.robot import LiveRobot, PickWorker, RobotEvents
from demo.loop.interactive import InteractConfig, RequestObserver, RequestOutcome, run_request
from demo.participants.protocol_checks import ParticipantError
from fusion.data.live_streams import (
    HEAD,
    PERSON_STREAMS,
    SESSION,
    label_rows,
    live_dataset,
    parse_desc_rows,
)
from fusion.data.writer import write_dataset

LIVE_OUTCOMES = ("handed_over", "gave_up", "pick_failed", "interrupted", "skipped")
OBSERVERS_DRAIN_S = 60.0  # at the session's end, the longest it waits for its observers to catch up


class MissingStreams(LookupError):
    """Some of the person's streams were not found: ``missing`` names their types."""

    def __init__(self, participant_id: str, missing: list[str], wait_s: float):
        self.missing = list(missing)
        super().__init__(f"no {', '.join(missing)} stream with desc/participant={participant_id!r} after "
                         f"{wait_s:g} s")


def connect(participant_id: str, wait_s: float = 10.0, hold_s: float = HOLD_S,
            on_error: Callable[[str], None] | None = None) -> LiveParticipant:
    """The live participant ``participant_id``: its streams resolved (MissingStreams
    after ``wait_s``), inlets open, clock corrections taken (one per source host,
    refreshed every ``demo.live.clock.REFRESH_S`` while the participant is open),
    the scene and calibration read from the session stream's desc (ValueError when
    they are not the spec's JSON)."""
    found, missing = lsl.resolve(participant_id, PERSON_STREAMS, wait_s)
    if missing:
        raise MissingStreams(participant_id, missing, wait_s)
    inlets = {s: lsl.open_inlet(info) for s, info in found.items()}
    full = inlets[SESSION].info(lsl.CONNECT_TIMEOUT_S)
    objects = parse_desc_rows(lsl.desc_text(full, "scene"), "desc/scene of the session stream")
    if not objects:
        raise ValueError(f"the session stream of {participant_id} has no desc/scene (the table's objects)")
    rows = parse_desc_rows(lsl.desc_text(full, "calibration"), "desc/calibration of the session stream")
    calibration = [{"participant_id": participant_id, **r} for r in rows]
    clocks = ClockKeeper.connect(found, inlets)
    person = LiveParticipant(participant_id, objects, calibration, inlets, clocks=clocks, hold_s=hold_s,
                             on_error=on_error)
    person.head_rate = lsl.nominal_rate(found[HEAD])
    return person


class LiveObserver:
    """What a viewer of a live session receives (all optional; called off the loop's
    thread, in order): the session's start, every fused row with its belief, every
    guess, answer and exclusion, each request's end (its ``per_request`` record)
    and every error."""

    def session(self, participant_id: str, objects: list[dict]) -> None:
        pass

    def row(self, request_id: int, t: float, row: dict, ids: list, belief) -> None:
        pass

    def guess(self, request_id: int, attempt: int, preview) -> None:
        pass

    def answer(self, request_id: int, preview, right: bool) -> None:
        pass

    def exclude(self, request_id: int, object_id: str) -> None:
        pass

    def request_end(self, record: dict) -> None:
        pass

    def error(self, message: str) -> None:
        pass


class _Dispatcher:
    """Calls the observers from one thread of its own: the loop only enqueues.  An
    observer that raises is reported once (``on_error``) and called no more."""

    def __init__(self, observers: Sequence[LiveObserver]):
        self.observers = list(observers)
        self.on_error: Callable[[str], None] = lambda message: None
        self._q: queue.Queue = queue.Queue()
        self._thread = None
        if self.observers:
            self._thread = threading.Thread(target=self._run, name="mrfetch-observers", daemon=True)
            self._thread.start()

    def __call__(self, name: str, *args) -> None:
        if self._thread is not None:
            self._q.put((name, args))

    def _run(self) -> None:
        while True:
            name, args = self._q.get()
            if name is None:
                return
            for o in list(self.observers):
                try:
                    getattr(o, name)(*args)
                except Exception as exc:  # noqa: BLE001 - a viewer's fault never stops the robot
                    self.observers.remove(o)
                    self.on_error(f"observer {type(o).__name__} dropped: its {name}() raised "
                                  f"{type(exc).__name__}: {exc}")

    def close(self, timeout: float = OBSERVERS_DRAIN_S) -> None:
        """Waits (at most ``timeout``) for the observers to take everything queued: a
        viewer that starts slowly (a fresh interpreter on a busy machine) still gets the
        whole session."""
        if self._thread is not None:
            self._q.put((None, ()))
            self._thread.join(timeout=timeout)
            if self._thread.is_alive():
                self.on_error(f"observers still busy {timeout:g} s after the session: left behind")


class _LoopObserver(RequestObserver):
    """run_request's observer in a live session: robot events, the recording's rows, the viewers."""

    def __init__(self, events: RobotEvents, worker: PickWorker, ids: list, dispatch: _Dispatcher):
        self.events, self.worker, self.ids, self.dispatch = events, worker, ids, dispatch
        self.rows: list[dict] = []
        self.guesses: list[tuple[float, str]] = []
        self.on_row: Callable | None = None  # the latency benchmark's probe

    def begin(self) -> None:
        self.rows, self.guesses = [], []

    def row(self, request_id, t, row, belief) -> None:
        if self.on_row is not None:
            self.on_row(row, belief)
        self.rows.append(row)
        self.events.belief(request_id, t, self.ids, belief)
        self.dispatch("row", request_id, t, row, self.ids, belief.copy())

    def guess(self, request_id, attempt, preview) -> None:
        self.guesses.append((preview.start, preview.object_id))
        oid, b, start, end = preview.object_id, preview.belief, preview.start, preview.end
        self.worker.publish_guess(oid, lambda wp: self.events.guess(request_id, attempt, oid, b, start, end, wp))
        self.dispatch("guess", request_id, attempt, preview)

    def answer(self, request_id, preview, right) -> None:
        self.dispatch("answer", request_id, preview, right)

    def exclude(self, request_id, object_id) -> None:
        self.events.exclude(request_id, object_id)
        self.dispatch("exclude", request_id, object_id)


@dataclass
class LiveResult:
    """A live session: the requests (RequestOutcome, outcome possibly "interrupted" or
    "skipped"), the robot's events sent, errors, malformed session samples, the
    recording's folder."""

    participant_id: str
    model: str
    outcomes: list[RequestOutcome] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    malformed: int = 0
    events: dict = field(default_factory=dict)
    recording: str = ""
    recorded_requests: int = 0
    ended: str = "session_end"  # or "lost" (the session stream), "interrupt" (Ctrl-C)
    wall_s: float = 0.0
    clock: dict = field(default_factory=dict)  # per source host: the clock correction and its refreshes

    def summary(self) -> dict:
        return {"participant_id": self.participant_id, "model": self.model, "ended": self.ended,
                "requests": len(self.outcomes), "per_request": [o.record() for o in self.outcomes],
                "outcomes": {k: sum(o.outcome == k for o in self.outcomes) for k in LIVE_OUTCOMES},
                "errors": self.errors, "malformed_session_samples": self.malformed, "events_sent": self.events,
                "recording": self.recording, "recorded_requests": self.recorded_requests, "wall_s": self.wall_s,
                "clock": self.clock}


class Recording:
    """The session as a ``mrfetch-dataset/1`` folder, rewritten whole (atomically)
    after every request: a request's rows labelled with its target (the
    request_start's, else the block handed over) and the robot's guesses; a
    request with neither is left out (the format needs a target), with a warning."""

    def __init__(self, folder, person: LiveParticipant):
        self.folder = Path(folder)
        self.person = person
        self.rows: list[dict] = []
        self.requests = 0
        self.left_out: list[int] = []
        rate = getattr(person, "head_rate", 0.0)
        self.sampling = float(rate) if rate and rate > 0 else "event"

    def add(self, request_id: int, rows: list[dict], target_id: str, handed_over: str | None, guesses) -> None:
        target = target_id or handed_over or ""
        if not rows:
            return
        if not target:
            self.left_out.append(request_id)
            return
        self.rows += label_rows(rows, target, guesses)
        self.requests += 1
        self.write()

    def write(self) -> None:
        if not self.rows:
            return
        p = self.person
        ds = live_dataset(p.participant_id, p.objects, p.calibration, self.rows, self.sampling,
                          source=f"mrfetch live {p.participant_id}")
        write_dataset(ds, self.folder)


def _interrupted(person, request_id: int, target_id: str) -> RequestOutcome:
    return RequestOutcome(person.participant_id, int(request_id), target_id, "interrupted", [], 0.0, 0.0, 0)


def run_session(person: LiveParticipant, filt, policy, events: RobotEvents, worker: PickWorker, *, model: str = "",
                config: InteractConfig = InteractConfig(), record=None, observers: Sequence[LiveObserver] = (),
                say: Callable[[str], None] = print, probe: Callable | None = None) -> LiveResult:
    """Requests until ``session_end`` (see the module docstring); ``filt`` the live
    filter on the person's table, ``policy`` the commit policy, ``record`` a folder
    for the recording (None: none), ``probe(row, belief)`` is called after each
    fused row (the latency benchmark).  Ctrl-C ends the session cleanly (``ended``
    "interrupt"), the recording kept."""
    t0 = time.perf_counter()
    result = LiveResult(person.participant_id, model)
    dispatch = _Dispatcher(observers)
    dispatch("session", person.participant_id, person.objects)
    events.on_error = lambda message: dispatch("error", message)
    dispatch.on_error = events.error
    filt.reset()
    loop_obs = _LoopObserver(events, worker, list(filt.object_ids_), dispatch)
    loop_obs.on_row = probe
    robot = LiveRobot(worker, person)
    recording = Recording(record, person) if record is not None else None

    def finish(outcome: RequestOutcome) -> None:
        result.outcomes.append(outcome)
        rec = outcome.record()
        dispatch("request_end", rec)
        tth = rec["time_to_handover"]
        say(f"r{outcome.request_id} {outcome.outcome}: {len(outcome.previews)} guess(es)"
            + (f", handed over {rec['handed_over_id']}, {tth:.2f} s from speech onset" if tth is not None else ""))
        if recording is not None:
            recording.add(outcome.request_id, loop_obs.rows, person.target_id, rec["handed_over_id"],
                          loop_obs.guesses)

    current = None
    previous = None  # the block handed over last: what "the same as before" means
    try:
        while True:
            doc = person.wait_request()
            if doc is None:
                result.ended = "lost" if person.interrupted else "session_end"
                break
            rid, target = int(doc["request_id"]), doc.get("target_id") or ""
            current = (rid, target)
            loop_obs.begin()
            say(f"r{rid} request_start" + (f" (target {target})" if target else ""))
            if target and target not in filt.object_ids_:  # without a target the answers alone decide
                events.error(f"request {rid}: request_start's target_id {target!r} is not on the table; "
                             "the request is skipped")
                while person.next_row() is not None:
                    pass
                finish(RequestOutcome(person.participant_id, rid, target, "skipped", [], 0.0, 0.0, 0))
                current = None
                continue
            try:
                outcome = run_request(person, filt, robot, policy, request_id=rid, target_id=target, config=config,
                                      previous_target=previous, observer=loop_obs)
            except ParticipantError as exc:
                if not person.interrupted:
                    raise
                events.error(str(exc))
                outcome = _interrupted(person, rid, target)
            if person.interrupted:
                outcome.outcome = "interrupted"
            elif outcome.handed_over:
                events.handover(rid, outcome.handed_over_id)
                previous = outcome.handed_over_id
            finish(outcome)
            current = None
            if person.interrupted and person.session_over:
                result.ended = "lost"
                break
    except KeyboardInterrupt:
        result.ended = "interrupt"
        say("interrupted (Ctrl-C): ending the session, keeping the recording")
        if current is not None:
            finish(_interrupted(person, *current))
    finally:
        dispatch.close()
        result.errors = list(events.errors) + [f"planner: {f}" for f in worker.failures]
        result.malformed = person.malformed
        result.events = dict(events.sent)
        if recording is not None:
            result.recording = str(recording.folder) if recording.requests else ""
            result.recorded_requests = recording.requests
        result.wall_s = time.perf_counter() - t0
        result.clock = person.clocks.summary()
    return result
