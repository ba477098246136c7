"""The LSL clock corrections of a live session: one per source host, refreshed
while the session runs (``mrfetch-live/1``, "Time").

liblsl measures the offset between a stream host's clock and this machine's in
the background, every few seconds once an inlet has asked for it;
``StreamInlet.time_correction()`` returns the newest estimate (at once, after the
first call).  Clocks drift (tens of ppm: milliseconds an hour or more), so the
robot asks again every ``REFRESH_S`` seconds instead of keeping the value it
took on connecting (:class:`ClockKeeper`), and takes an estimate that differs from
the one in force by ``TOLERANCE_S`` or more (a smaller change is the estimate's
noise: on one machine the offset is 0 give or take some microseconds).

One correction per source host (:class:`HostClock`): a headset's streams carry
the timestamps of one clock, so samples it stamped together must stay together.
A new estimate therefore takes effect from a *source* time ``SWITCH_AHEAD_S``
after the host's clock reads now: every sample the host stamped before that
keeps the old correction and every later one gets the new, whichever stream it
came on and whenever its reader thread sees it.  A refresh never splits samples
stamped together into two rows.

Usage::

    keeper = ClockKeeper.connect(infos, inlets)      # the first estimate of each host
    ts_here = keeper.clock_of(stream).correct(ts)    # a pulled sample's timestamp, on this clock
    keeper.start(); ...; keeper.close()              # the refresh thread
"""
from __future__ import annotations

import bisect
import math
import threading
from collections.abc import Callable

from demo.live import lsl

REFRESH_S = 2.0  # liblsl's own update interval (TimeUpdateInterval) by default: nothing fresher to read sooner
SWITCH_AHEAD_S = 0.5  # a new correction applies to what the host stamps from this long after its "now"
TOLERANCE_S = 0.001  # a new estimate this close to the one in force is its noise (liblsl: well below 1 ms wired)
KEEP_STEPS = 16  # corrections kept for samples that arrive late (16 x 2 s: longer than any hold)


class HostClock:
    """The correction of one source host's clock, as steps in the host's own time:
    ``correct(ts)`` adds the correction in force at source time ``ts``."""

    def __init__(self, host: str, correction: float):
        self.host = host
        self._steps: tuple = ((-math.inf,), (float(correction),))  # (starts, values): one attribute, read at once
        self.first = self.latest = float(correction)
        self.refreshes = 0  # estimates read
        self.taken = 0  # ... and taken

    @property
    def correction(self) -> float:
        """The newest estimate."""
        return self._steps[1][-1]

    def correct(self, ts: float) -> float:
        """``ts`` (the host's clock) on this machine's clock."""
        starts, values = self._steps  # one consistent pair: update replaces it whole
        if len(values) == 1:
            return ts + values[0]
        return ts + values[bisect.bisect_right(starts, ts) - 1]

    def update(self, correction: float, now: float, ahead_s: float = SWITCH_AHEAD_S,
               tolerance_s: float = TOLERANCE_S) -> bool:
        """A new estimate, taken at ``now`` (this machine's clock): where it differs from
        the one in force by ``tolerance_s`` or more (less is the estimate's own noise,
        and request times stay as the host stamped them), it applies from the host's
        time ``now - correction + ahead_s`` on.  True when it was taken."""
        correction = float(correction)
        self.refreshes += 1
        self.latest = correction
        starts, values = self._steps
        if abs(correction - values[-1]) < tolerance_s:
            return False
        start = now - values[-1] + ahead_s
        if len(starts) > 1 and start <= starts[-1]:  # two updates within ahead_s: the newer replaces the pending one
            starts, values = starts[:-1], values[:-1]
        starts, values = (starts + (start,))[-KEEP_STEPS:], (values + (correction,))[-KEEP_STEPS:]
        self._steps = ((-math.inf,) + starts[1:], values)  # the oldest kept applies to everything before
        self.taken += 1
        return True

    def summary(self) -> dict:
        """The correction in force, the first, the newest estimate read, how many were read and taken."""
        return {"correction_s": self.correction, "first_s": self.first, "latest_s": self.latest,
                "refreshes": self.refreshes, "taken": self.taken}


class ClockKeeper:
    """The clocks of a participant's streams ({stream type: HostClock}, the streams
    of one host sharing one) and the thread that refreshes them every ``refresh_s``
    from any live inlet of the host (``inlets``: {stream type: inlet}; an inlet
    whose stream is lost is passed over).  ``on_error`` hears a host whose
    correction could not be refreshed."""

    def __init__(self, clocks: dict, inlets: dict, *, refresh_s: float = REFRESH_S,
                 now: Callable[[], float] = lsl.local_clock, on_error: Callable[[str], None] | None = None):
        self.clocks = dict(clocks)
        self.inlets = dict(inlets)
        self.refresh_s = float(refresh_s)
        self.now = now
        self.on_error = on_error
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._failed: set[str] = set()

    @classmethod
    def connect(cls, infos: dict, inlets: dict, timeout: float = lsl.CONNECT_TIMEOUT_S, **kwargs) -> ClockKeeper:
        """The first correction of each source host (``infos``: {stream type:
        StreamInfo}, their ``hostname()``), asked of its first inlet."""
        by_host: dict[str, HostClock] = {}
        clocks = {}
        for s, inlet in inlets.items():
            host = infos[s].hostname()
            if host not in by_host:
                by_host[host] = HostClock(host, inlet.time_correction(timeout))
            clocks[s] = by_host[host]
        return cls(clocks, inlets, **kwargs)

    def clock_of(self, stream: str) -> HostClock:
        return self.clocks[stream]

    def hosts(self) -> dict[str, HostClock]:
        return {c.host: c for c in self.clocks.values()}

    def refresh(self) -> None:
        """Asks each host's first live inlet for its newest correction (liblsl's background estimate)."""
        for host, clock in self.hosts().items():
            for s, c in self.clocks.items():
                if c is not clock:
                    continue
                try:
                    value = self.inlets[s].time_correction(lsl.CONNECT_TIMEOUT_S)
                except (lsl.LostError, TimeoutError):
                    continue  # that stream is gone (its reader reports it): another of the host's
                clock.update(value, self.now())
                self._failed.discard(host)
                break
            else:
                if host not in self._failed and self.on_error is not None:
                    self.on_error(f"no clock correction from {host}: every stream of it is lost; keeping "
                                  f"{clock.correction * 1000:+.3f} ms")
                self._failed.add(host)

    def _run(self) -> None:
        while not self._stop.wait(self.refresh_s):
            self.refresh()

    def start(self) -> ClockKeeper:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="lsl-clock", daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def summary(self) -> dict:
        """{host: HostClock.summary()}."""
        return {host: c.summary() for host, c in self.hosts().items()}
