"""The live view: the page of :mod:`demo.view.scene`, fed while a session runs.

``mrfetch live --view`` (and any loop that wants a page) creates a :class:`LiveView`
and calls its methods from the loop's own thread as things happen::

    view = LiveView(objects, participant_id="p01").start()    # serves http://127.0.0.1:8080
    view.new_request(0, target_id="o04")
    view.row(row, filt.step(row))                              # after each fused row
    view.guess("o02", t, waypoints=plan.waypoints, times=plan.times, ee_path=plan.ee_path,
               motion_start_t=t + plan.planning_time_s, belief=0.91)
    view.exclude("o02", t)                                     # when the filter excludes it
    view.answer("o02", False, t_answer)
    view.close()

Every method only copies its arguments and puts them on a queue (``queue.SimpleQueue``:
no lock held across calls, never blocks, a few microseconds), so the filter's hot path
does not wait for the browser.  The view's own thread takes what is queued, applies
it to the request's :class:`~demo.view.timeline.RequestTimeline` and redraws at most
``max_fps`` times a second, showing the newest moment.  An update the timeline
refuses (an unknown object, a row out of time order) is dropped with a warning from
the view's thread and counted in ``rejected``; it never raises in the caller.
"""
from __future__ import annotations

import queue
import threading
import time
import warnings
from collections.abc import Mapping, Sequence

import numpy as np
import viser

from demo.view.scene import ViewerPage
from demo.view.timeline import Guess, RequestTimeline


class LiveView:
    """A page that follows a live session (see the module docstring).

    ``objects``: the scene's objects.csv rows; ``host``/``port`` where to serve
    (127.0.0.1 by default: pass another host knowingly), or ``server`` an existing
    ``viser.ViserServer``.  ``max_fps`` bounds the redraws.
    """

    def __init__(self, objects: Sequence[Mapping], *, participant_id: str = "", host: str = "127.0.0.1",
                 port: int = 8080, server: viser.ViserServer | None = None, max_fps: float = 10.0,
                 title: str = "live"):
        self.objects = [dict(o) for o in objects]
        self.participant_id, self.host, self.port, self.max_fps, self.title = (participant_id, host, port,
                                                                               max_fps, title)
        RequestTimeline(self.objects)  # validates the scene now, in the caller
        self._server = server
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._idle = threading.Event()
        self.page: ViewerPage | None = None
        self.timeline: RequestTimeline | None = None
        self.applied = 0
        self.rejected = 0

    # -- the caller's side: copy and enqueue, nothing else ------------------------------
    def new_request(self, request_id: int, target_id: str = "") -> None:
        self._queue.put(("request", (int(request_id), str(target_id))))

    def row(self, row: Mapping, belief) -> None:
        self._queue.put(("row", (dict(row), np.array(belief, dtype=float))))

    def guess(self, object_id: str, t: float, *, belief: float = float("nan"), voluntary: bool = True,
              motion_start_t: float | None = None, waypoints=(), times=(), ee_path=()) -> None:
        self._queue.put(("guess", dict(object_id=str(object_id), t=float(t), belief=float(belief),
                                       voluntary=bool(voluntary),
                                       motion_start_t=float(t if motion_start_t is None else motion_start_t),
                                       waypoints=np.array(waypoints, dtype=float),
                                       times=np.array(times, dtype=float), ee_path=np.array(ee_path, dtype=float))))

    def answer(self, object_id: str, correct: bool, t: float) -> None:
        self._queue.put(("answer", (str(object_id), bool(correct), float(t))))

    def exclude(self, object_id: str, t: float) -> None:
        self._queue.put(("exclude", (str(object_id), float(t))))

    # -- the view's side ---------------------------------------------------------------
    @property
    def server(self) -> viser.ViserServer:
        if self._server is None:
            raise RuntimeError("LiveView: not started")
        return self._server

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.server.get_port()}"

    def start(self) -> "LiveView":
        """Serves the page and starts the view's thread; returns self."""
        if self._server is None:
            self._server = viser.ViserServer(host=self.host, port=self.port, verbose=False)
        self.timeline = RequestTimeline(self.objects, participant_id=self.participant_id, title=self.title)
        self.page = ViewerPage(self._server, self.timeline, title=self.title)
        self._thread = threading.Thread(target=self._run, name="mrfetch-live-view", daemon=True)
        self._thread.start()
        return self

    def wait_idle(self, timeout: float = 10.0) -> bool:
        """Blocks until everything queued so far is drawn (tests, the end of a session)."""
        self._idle.clear()
        self._queue.put(("idle", None))
        return self._idle.wait(timeout)

    def close(self) -> None:
        """Stops the view's thread and the server it started."""
        self._stop.set()
        self._queue.put(("stop", None))
        if self._thread is not None:
            self._thread.join(timeout=5)
        if self.page is not None:
            self.page.close()
        if self._server is not None:
            self._server.stop()

    def _apply(self, kind: str, payload) -> None:
        tl = self.timeline
        if kind == "request":
            rid, target = payload
            title = f"{self.title}: {self.participant_id} request {rid}".strip()
            self.timeline = RequestTimeline(self.objects, participant_id=self.participant_id, request_id=rid,
                                            target_id=target, title=title)
            self.page.set_timeline(self.timeline, title)
        elif kind == "row":
            tl.add_row(*payload)
        elif kind == "guess":
            tl.add_guess(Guess(**payload))
        elif kind == "answer":
            tl.answer(*payload)
        elif kind == "exclude":
            tl.exclude(*payload)

    def _run(self) -> None:
        period = 1.0 / self.max_fps
        last_draw = 0.0
        dirty = False
        while not self._stop.is_set():
            try:
                items = [self._queue.get(timeout=period)]
            except queue.Empty:
                items = []
            while True:  # drain what is queued: one redraw for many rows
                try:
                    items.append(self._queue.get_nowait())
                except queue.Empty:
                    break
            idle = False
            for kind, payload in items:
                if kind == "stop":
                    return
                if kind == "idle":
                    idle = True
                    continue
                try:
                    self._apply(kind, payload)
                    self.applied += 1
                    dirty = True
                except ValueError as exc:
                    self.rejected += 1
                    warnings.warn(f"LiveView: {kind} update dropped: {exc}", stacklevel=1)
            now = time.perf_counter()
            if dirty and (idle or now - last_draw >= period):
                self.page.refresh(follow=True)
                last_draw, dirty = now, False
            if idle:
                self._idle.set()
