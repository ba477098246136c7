"""A live person as a :class:`~demo.participants.protocol.Participant`: the rows come
from the person's LSL streams (``mrfetch-live/1``), merged as the spec says.

One reader thread per inlet pulls samples (with the clock correction of the
stream's host added, :mod:`demo.live.clock`: streams from one machine share one
correction, refreshed while the session runs, so samples that one headset
stamped together stay together) into one queue; ``next_row``
orders them by timestamp and makes a row per distinct timestamp
(:class:`~fusion.data.live_streams.RowMerger`).  A row is made once every stream
stamped with the previous two rows' times (and still there) has reached its timestamp,
or ``hold_s`` after its first sample arrived: streams sampled together (a headset's
trackers, the stand-in's speech) are waited for, since they come over separate
connections, while a stream on its own rate (a 30 Hz hand tracker beside a 90 Hz
head) or one that sends only at changes never holds the filter longer than that.

The session stream drives the requests: :meth:`LiveParticipant.wait_request`
returns the next ``request_start``; ``next_row`` returns None at its
``request_end`` (or when the session stream is lost: ``interrupted``).  A
``feedback`` sample is the answer to the preview shown last (:meth:`answer`).
A malformed session sample is reported (``on_error``), counted and skipped; a
sensor stream that vanishes becomes a tracking loss of its modality from then on.
"""
from __future__ import annotations

import heapq
import math
import queue
import threading
import time
from collections.abc import Callable

from demo.live import lsl
from demo.live.clock import ClockKeeper, HostClock
from fusion.data.live_streams import (
    SENSOR_STREAMS,
    SESSION,
    SAME_TIME_S,
    SPEECH,
    T_DECIMALS,
    RowMerger,
    SessionSampleError,
    parse_session_sample,
)

HOLD_S = 0.050  # default: longest a row waits for a stream that came with the previous row
_LOST = "lost"
_PRIO = {"request_start": 0, "feedback": 1, "request_end": 2, "session_end": 2}


class _Reader(threading.Thread):
    """Pulls one inlet's samples into the shared queue as (timestamp, stream, values, arrival)."""

    def __init__(self, stream: str, inlet, clock: HostClock, out: queue.Queue):
        super().__init__(name=f"lsl-{stream}", daemon=True)
        self.stream, self.inlet, self.clock, self.out = stream, inlet, clock, out
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            try:
                # pull_sample returns at the first sample (pull_chunk with a timeout would wait to
                # fill its buffer); then what else has come, without waiting
                first, ts0 = self.inlet.pull_sample(timeout=0.05)
                if first is None:
                    continue
                chunk, stamps = self.inlet.pull_chunk(timeout=0.0)
                chunk, stamps = [first] + list(chunk), [ts0] + list(stamps)
            except lsl.LostError:
                self.out.put((math.inf, self.stream, _LOST, time.perf_counter()))
                return
            if chunk:
                arrival = time.perf_counter()
                for values, ts in zip(chunk, stamps):
                    self.out.put((self.clock.correct(ts), self.stream, values, arrival))


class LiveParticipant:
    """The person behind ``inlets`` ({stream type: pylsl inlet}, all five of the
    person's streams), with their table and calibration from ``desc``; ``clocks``
    their hosts' clock corrections (a :class:`~demo.live.clock.ClockKeeper`, refreshed
    from its own thread while the participant is open; None: no correction).

    Protocol: ``participant_id``, ``objects``, ``calibration``, ``start``,
    ``next_row``, ``show``, and the optional ``answer``.  Beside it:
    :meth:`wait_request`, ``interrupted`` (the session stream was lost),
    ``malformed`` (session samples skipped), ``session_over``, ``last_arrival``
    (perf_counter time the newest sample of the last row arrived), ``request_ts``
    (the LSL time of the current request's start)."""

    def __init__(self, participant_id: str, objects: list[dict], calibration: list[dict], inlets: dict, *,
                 clocks: ClockKeeper | None = None, hold_s: float = HOLD_S,
                 on_error: Callable[[str], None] | None = None):
        self.participant_id = participant_id
        self.objects = objects
        self.calibration = calibration
        self.hold_s = float(hold_s)
        self.on_error = on_error or (lambda msg: None)
        self._queue: queue.Queue = queue.Queue()
        self._heap: list = []
        self._seq = 0
        self._merger = RowMerger(participant_id)
        self._last_ts = dict.fromkeys(SENSOR_STREAMS + (SPEECH,), -math.inf)
        self._lockstep = set(SENSOR_STREAMS + (SPEECH,))  # the streams stamped with the last row's time
        self._lockstep_before = set(self._lockstep)  # ... and with the row before it
        self._prev_ts = math.nan
        self.alive = set(inlets)
        self.interrupted = False
        self.session_over = False
        self.malformed = 0
        self.request_id: int | None = None
        self.target_id = ""
        self.request_ts = math.nan
        self._in_request = False
        self._session_ts = -math.inf  # the newest session sample's timestamp
        self._last_t = 0.0
        self._answer: str | None = None
        self.shown: tuple | None = None
        self.last_arrival = math.nan
        self.clocks = clocks or ClockKeeper({s: HostClock("", 0.0) for s in inlets}, inlets)
        self._readers = [_Reader(s, inlet, self.clocks.clock_of(s), self._queue) for s, inlet in inlets.items()]
        for r in self._readers:
            r.start()
        if clocks is not None:
            clocks.on_error = clocks.on_error or (lambda msg: self.on_error(msg))
            clocks.start()

    # -------------------------------------------------------------- the queue, in timestamp order
    def _push(self, ts: float, stream: str, values, arrival: float) -> None:
        if values == _LOST:
            self._lost(stream)
            return
        prio = 1
        if stream == SESSION:
            try:
                doc = parse_session_sample(values[0])
            except SessionSampleError as exc:
                self.malformed += 1
                self.on_error(f"malformed session sample #{self.malformed} skipped: {exc}")
                return
            prio = _PRIO[doc["event"]]
            values = doc
            self._session_ts = max(self._session_ts, ts)
            # a start comes before, an end after, the samples stamped with it (within SAME_TIME_S)
            doc["_ts"] = ts
            ts += SAME_TIME_S * (prio - 1)
        else:
            self._last_ts[stream] = max(self._last_ts[stream], ts)
            if abs(ts - self._prev_ts) <= SAME_TIME_S:  # late, but stamped with the last row: in lockstep
                self._lockstep.add(stream)
        self._seq += 1
        # the hold counts from now, when the loop sees the sample (it may be behind the readers)
        heapq.heappush(self._heap, (ts, prio, self._seq, stream, values, arrival, time.perf_counter()))

    def _lost(self, stream: str) -> None:
        self.alive.discard(stream)
        if stream == SESSION:
            self.interrupted = self.session_over = True
            self.on_error(f"lost the session stream of {self.participant_id}: the request is interrupted")
        else:
            self._merger.forget(stream)
            what = "speech" if stream == SPEECH else stream
            self.on_error(f"lost stream {what} of {self.participant_id}: a tracking loss from now on")

    def _drain(self, timeout: float) -> None:
        try:
            item = self._queue.get(timeout=max(0.0, timeout)) if timeout > 0 else self._queue.get_nowait()
        except queue.Empty:
            return
        self._push(*item)
        while True:
            try:
                self._push(*self._queue.get_nowait())
            except queue.Empty:
                return

    def _ready_in(self, ts: float, seen: float) -> float:
        """0 when the group at ``ts`` may be used now, else how long to wait at most."""
        now = time.perf_counter()
        ts = ts - SAME_TIME_S
        awaited = self._lockstep & self._lockstep_before
        # between requests a row also waits for the session stream: its request_start, stamped
        # with the first row, may come after the row's samples (another connection, another
        # reader thread), and a row taken before it would be the person's state, not a row
        session_due = not self._in_request and SESSION in self.alive and self._session_ts < ts
        if not session_due and all(self._last_ts[s] >= ts for s in awaited if s in self.alive):
            return 0.0
        return max(0.0, seen + self.hold_s - now)

    def _next_group(self, idle_s: float):
        """The earliest complete group of samples: a list of heap items, or None after ``idle_s`` without one."""
        deadline = time.perf_counter() + idle_s
        while True:
            self._drain(0.0)  # what the readers have: a late sample of this row may be waiting there
            if self._heap:
                ts, seen = self._heap[0][0], self._heap[0][6]
                wait = self._ready_in(ts, seen)
                if wait == 0.0:
                    group = [heapq.heappop(self._heap)]
                    while self._heap and self._heap[0][0] - ts <= SAME_TIME_S and self._heap[0][1] == group[0][1]:
                        group.append(heapq.heappop(self._heap))
                    return group
            else:
                wait = 0.05
            if self.session_over and SESSION not in self.alive and not self._heap:
                return None
            left = deadline - time.perf_counter()
            if left <= 0:
                return None
            self._drain(min(wait, left))

    # -------------------------------------------------------------- requests
    def wait_request(self, timeout: float | None = None) -> dict | None:
        """The next ``request_start`` (its JSON), the samples before it taken as the
        person's state; None at ``session_end``, when the session stream is lost, or
        after ``timeout`` s (None: wait for ever)."""
        end = math.inf if timeout is None else time.perf_counter() + timeout
        while not self.session_over:
            group = self._next_group(min(0.5, max(0.0, end - time.perf_counter())))
            if group is None:
                if time.perf_counter() >= end:
                    return None
                continue
            for ts, _, _, stream, values, _, _ in group:
                if stream != SESSION:
                    self._merger.update(stream, values)
                    continue
                if values["event"] == "session_end":
                    self.session_over = True
                    return None
                if values["event"] == "request_start":
                    self.request_id = int(values["request_id"])
                    self.target_id = values.get("target_id") or ""
                    self.request_ts = values["_ts"]
                    self._merger.begin(self.request_id, self.target_id)
                    self._in_request = True
                    self.interrupted = SESSION not in self.alive
                    self._last_t = 0.0
                    self._answer, self.shown = None, None
                    return values
        return None

    def start(self, request_id: int, target_id: str) -> None:
        if not self._in_request or request_id != self.request_id:
            raise ValueError(f"{self.participant_id}: request {request_id} was not started by the session stream "
                             f"(current: {self.request_id})")

    def next_row(self) -> dict | None:
        while self._in_request:
            if self.interrupted:
                self._in_request = False
                return None
            group = self._next_group(0.5)
            if group is None:
                continue
            row_due = False
            for ts, _, _, stream, values, arrival, seen in group:
                if stream == SESSION:
                    event = values["event"]
                    if event == "feedback":
                        self._answer = values["answer"]
                    elif event in ("request_end", "session_end"):
                        self._in_request = False
                        self.session_over = event == "session_end"
                        return None
                    elif event == "request_start":  # a new request before this one ended
                        self.on_error(f"request_start of request {values['request_id']} before request "
                                      f"{self.request_id} ended: request {self.request_id} is interrupted")
                        self.interrupted = True
                        heapq.heappush(self._heap, (ts, 0, 0, stream, values, arrival, seen))
                        self._in_request = False
                        return None
                    continue
                self._merger.update(stream, values)
                if ts >= self.request_ts:
                    self.last_arrival = arrival if not row_due else max(arrival, self.last_arrival)
                    row_due = True
            if row_due:
                streams = {item[3] for item in group}
                if abs(group[0][0] - self._prev_ts) <= SAME_TIME_S:  # the rest of the last row's samples
                    self._lockstep |= streams
                else:
                    self._lockstep_before, self._lockstep = self._lockstep, streams
                    self._prev_ts = group[0][0]
                t = max(self._last_t, round(group[0][0] - self.request_ts, T_DECIMALS))
                self._last_t = t
                return self._merger.row(t)
        return None

    def show(self, object_id: str, start: float, end: float) -> None:
        """The robot previews ``object_id``: a later ``feedback`` answers this preview.
        (The ``guess`` event itself is published by the robot, with its waypoints.)"""
        self.shown = (object_id, float(start), float(end))
        self._answer = None

    def answer(self) -> str | None:
        """The explicit answer (``feedback``) to the preview shown last; None while there is none."""
        return self._answer

    def close(self) -> None:
        self.clocks.close()
        for r in self._readers:
            r.stop.set()
        for r in self._readers:
            r.join(timeout=1.0)
