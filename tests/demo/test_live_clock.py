"""The clock corrections of a live session (demo/live/clock.py): refreshed while the
session runs, one per source host, a change taken from a source time ahead so that
samples stamped together stay together.  On loopback every stream shares this
machine's clock (the offset is 0 give or take microseconds), so the drift is made
with inlets of a test's own (they give the samples and ``time_correction``, as
pylsl's inlets do); the refresh itself is shown on real LSL inlets."""
from __future__ import annotations

import json
import math
import os
import threading
import time

import pytest

pytestmark = [pytest.mark.extras,
              pytest.mark.filterwarnings("ignore::fusion.filter.calibration.CalibrationFallbackWarning")]
pytest.importorskip("pylsl")

from demo.live.clock import REFRESH_S, SWITCH_AHEAD_S, TOLERANCE_S, ClockKeeper, HostClock  # noqa: E402
from demo.live.headset import Headset  # noqa: E402
from demo.live.participant import LiveParticipant  # noqa: E402
from demo.live.session import connect  # noqa: E402
from fusion.data.live_streams import HEAD, LEFT, RIGHT, SESSION, SPEECH  # noqa: E402
from tests.demo.scripted_people import ScriptedPerson  # noqa: E402

OBJECTS = [{"object_id": "o01", "x": 0.1, "y": 0.0, "z": 0.02, "colour": "red", "shape": "cube", "size": "small"}]


def test_a_refresh_applies_from_a_source_time_ahead_and_ignores_noise():
    clock = HostClock("headset", -1000.0)
    assert clock.correct(1001.0) == pytest.approx(1.0)
    assert clock.update(-1000.0 - TOLERANCE_S / 2, now=1.0) is False  # the estimate's noise: kept as it was
    assert clock.correction == -1000.0 and clock.refreshes == 1
    assert clock.update(-1000.004, now=2.0) is True
    switch = 2.0 + 1000.0 + SWITCH_AHEAD_S  # the host's time when it takes effect
    assert clock.correct(switch - 1e-6) == pytest.approx(switch - 1e-6 - 1000.0)
    assert clock.correct(switch) == pytest.approx(switch - 1000.004)
    assert clock.correction == -1000.004 and clock.summary()["taken"] == 1


class FakeInlet:
    """An inlet of a host whose clock the test sets: it hands over its samples
    (timestamps on the host's clock) up to ``released`` and answers
    ``time_correction`` with the host's current offset."""

    def __init__(self, samples, offset):
        self.samples, self.offset = list(samples), offset
        self.released = -math.inf
        self.lock = threading.Lock()

    def _take(self, n):
        with self.lock:
            out = []
            while self.samples and self.samples[0][0] <= self.released and len(out) < n:
                out.append(self.samples.pop(0))
            return out

    def pull_sample(self, timeout=0.0):
        got = self._take(1)
        if not got:
            time.sleep(min(timeout, 0.01))
            return None, None
        return got[0][1], got[0][0]

    def pull_chunk(self, timeout=0.0):
        got = self._take(10**6)
        return [v for _, v in got], [ts for ts, _ in got]

    def time_correction(self, timeout=0.0):
        return self.offset()


def test_rows_of_two_hosts_stay_aligned_after_one_host_s_clock_moves():
    """The headset (head, hands, session) on a clock 1000 s ahead of this machine,
    the speech recogniser on another host on this machine's clock.  At true time 2.5 s
    the headset's clock jumps 4 ms ahead (a slew): once the refresh has read the new
    offset, its samples and the recogniser's of the same moment make one row again;
    with the correction taken at connection they would stay 4 ms apart for ever."""
    dt, n = 0.1, 50
    jump_at, jump = 2.5, 0.004
    times = [round(k * dt, 6) for k in range(n)]

    def headset_clock(t):
        return t + 1000.0 + (jump if t >= jump_at else 0.0)

    head = [(headset_clock(t), [t, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]) for t in times]
    hands = [(headset_clock(t), [math.nan] * 7) for t in times]
    speech = [(t, ["1", f"w{k}"]) for k, t in enumerate(times)]
    session = [(headset_clock(0.0), [json.dumps({"event": "request_start", "request_id": 0, "target_id": "o01"})]),
               (headset_clock(times[-1] + 0.05), [json.dumps({"event": "request_end", "reason": "confirmed"})])]
    now = {"local": 0.0}
    offset = {"headset": -1000.0}
    inlets = {HEAD: FakeInlet(head, lambda: offset["headset"]), LEFT: FakeInlet(hands, lambda: offset["headset"]),
              RIGHT: FakeInlet(list(hands), lambda: offset["headset"]),
              SESSION: FakeInlet(session, lambda: offset["headset"]), SPEECH: FakeInlet(speech, lambda: 0.0)}
    hosts = {HEAD: "headset", LEFT: "headset", RIGHT: "headset", SESSION: "headset", SPEECH: "pc"}
    clocks = {"headset": HostClock("headset", -1000.0), "pc": HostClock("pc", 0.0)}
    keeper = ClockKeeper({s: clocks[h] for s, h in hosts.items()}, inlets, refresh_s=3600, now=lambda: now["local"])

    def release(until):  # true time
        for s, inlet in inlets.items():
            with inlet.lock:
                inlet.released = until if hosts[s] == "pc" else headset_clock(until)
        time.sleep(0.3)  # the readers take them

    person = LiveParticipant("clk", OBJECTS, [], inlets, clocks=keeper, hold_s=0.05)
    try:
        release(2.65)
        offset["headset"] = -1000.0 - jump  # liblsl's estimate has seen the jump
        now["local"] = 2.65
        keeper.refresh()
        release(math.inf)
        assert person.wait_request(5.0)["request_id"] == 0
        rows = []
        while (row := person.next_row()) is not None:
            rows.append(row)
    finally:
        person.close()
    switch = 2.65 + SWITCH_AHEAD_S - jump  # the true time from which the headset's samples get the new offset
    late = [r for r in rows if r["t"] >= switch + 1e-6]
    assert [r["t"] for r in late] == [t for t in times if t >= switch]  # one row per moment, on the true time
    assert all(r["head_x"] == r["t"] and r["speech_text"] == f"w{round(r['t'] / dt)}" for r in late)
    stale = [r for r in rows if jump_at <= r["t"] < switch - 1e-6]  # before the refresh took effect: 4 ms apart
    assert stale and any(r["head_x"] != r["t"] for r in stale)
    assert keeper.summary()["headset"]["taken"] == 1 and keeper.summary()["pc"]["correction_s"] == 0.0


def test_a_live_participant_refreshes_its_real_inlets_corrections(tmp_path, monkeypatch):
    """On real LSL inlets (loopback): ``connect`` takes each host's correction and the
    participant's clock thread asks liblsl again every REFRESH_S seconds."""
    cfg = tmp_path / "lsl_api.cfg"
    cfg.write_text("[lab]\nKnownPeers = {127.0.0.1}\n")
    monkeypatch.setenv("LSLAPICFG", str(cfg))  # (liblsl reads it once, at its first use in this process)
    pid = f"clk-{os.getpid()}"
    headset = Headset(ScriptedPerson([dict(o) for o in OBJECTS], participant_id=pid), say=lambda s: None)
    person = connect(pid, 15)
    try:
        time.sleep(REFRESH_S * 1.5)
        (host,) = person.clocks.summary().values()  # the stand-in's five streams: one host
        assert host["refreshes"] >= 1
        assert abs(host["latest_s"]) < 0.001 and host["taken"] == 0  # one machine: no offset to take
    finally:
        person.close()
        headset.close()


def test_a_request_start_later_than_its_first_row_s_samples_still_gets_that_row():
    """The request_start and the first row are stamped together but come over separate
    connections: where the row's samples come first (a busy machine), the row still
    waits for the session stream (at most the hold) and is the request's first row,
    not the person's state before it."""
    times = [0.0, 0.25, 0.5]
    head = [(t, [t, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]) for t in times]
    hands = [(t, [math.nan] * 7) for t in times]
    speech = [(t, ["1", f"w{k}"]) for k, t in enumerate(times)]
    session = [(0.0, [json.dumps({"event": "request_start", "request_id": 0, "target_id": "o01"})]),
               (0.5, [json.dumps({"event": "request_end", "reason": "confirmed"})])]
    inlets = {HEAD: FakeInlet(head, lambda: 0.0), LEFT: FakeInlet(hands, lambda: 0.0),
              RIGHT: FakeInlet(list(hands), lambda: 0.0), SPEECH: FakeInlet(speech, lambda: 0.0),
              SESSION: FakeInlet(session, lambda: 0.0)}
    person = LiveParticipant("late", OBJECTS, [], inlets, hold_s=1.0)
    try:
        for s in (HEAD, LEFT, RIGHT, SPEECH):
            inlets[s].released = math.inf
        got = {}
        waiter = threading.Thread(target=lambda: got.update(start=person.wait_request(5.0)))
        waiter.start()
        time.sleep(0.3)  # the row's samples are in; the session stream's reader is behind
        inlets[SESSION].released = math.inf
        waiter.join(5.0)
        assert got["start"]["request_id"] == 0
        rows = []
        while (row := person.next_row()) is not None:
            rows.append(row)
    finally:
        person.close()
    assert [(r["t"], r["speech_text"]) for r in rows] == [(0.0, "w0"), (0.25, "w1"), (0.5, "w2")]
