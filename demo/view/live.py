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

Every method only copies its arguments and puts them on a ``multiprocessing`` queue
(it never blocks; the queue's feeder thread pickles them), so the filter's hot path
does not wait for the browser.  The page lives in a child process (the viser server,
the :class:`~demo.view.timeline.RequestTimeline` of the request, the drawing): a
drawing thread in the caller's process would hold the GIL while it draws, and on a
loaded machine the operating system deschedules it while it holds it, which is what
the filter's latency would feel (bench/bench_view_live.py measured both).  The child
applies what is queued and redraws at most ``max_fps`` times a second, showing the
newest moment.  An update the timeline refuses (an unknown object, a row out of time
order) is dropped there with a warning on stderr and counted in ``rejected``; it never
raises in the caller.
"""
from __future__ import annotations

import multiprocessing as mp
import queue
import sys
import threading
import time
from collections.abc import Mapping, Sequence

import numpy as np
import viser

from demo.live.session import LiveObserver
from demo.view.scene import ViewerPage
from demo.view.timeline import Guess, RequestTimeline


class LiveView:
    """A page that follows a live session (see the module docstring).

    ``objects``: the scene's objects.csv rows; ``host``/``port`` where to serve
    (127.0.0.1 by default: pass another host knowingly; port 0: any free one, see
    :attr:`port` after :meth:`start`).  ``max_fps`` bounds the redraws.
    """

    def __init__(self, objects: Sequence[Mapping], *, participant_id: str = "", host: str = "127.0.0.1",
                 port: int = 8080, max_fps: float = 10.0, title: str = "live", start_timeout_s: float = 60.0):
        self.objects = [dict(o) for o in objects]
        RequestTimeline(self.objects)  # validates the scene now, in the caller
        self.participant_id, self.host, self.port, self.max_fps, self.title = (participant_id, host, port,
                                                                               max_fps, title)
        self.start_timeout_s = start_timeout_s
        self._ctx = mp.get_context("spawn")  # a fresh interpreter: no fork of the caller's threads or clients
        self._queue = self._ctx.Queue()
        self._replies = self._ctx.Queue()
        self._process = None
        self._reply_lock = threading.Lock()
        self._served = threading.Event()  # the child's first reply came: the port, or an error
        # "idle" replies, whoever read them off the child's queue (wait_started may, in
        # another thread, while wait_idle waits): wait_idle takes them from here
        self._idle: queue.Queue = queue.Queue()
        self.error = ""  # why the child could not serve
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

    # -- the child's lifetime ------------------------------------------------------------
    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}"

    @property
    def served(self) -> bool:
        """The child serves the page (known once :meth:`wait_started` or :meth:`wait_idle` saw its port)."""
        return self._served.is_set() and not self.error

    def start(self) -> "LiveView":
        """Starts the child process and waits until its page is served; returns self.
        RuntimeError with the child's reason when it cannot serve (a port in use, ...)."""
        return self.launch().wait_started()

    def launch(self) -> "LiveView":
        """Starts the child process without waiting for it (see :meth:`wait_started`);
        returns self.  What is fed meanwhile waits in the queue and is drawn once the
        page is up: a caller that must not stall (the live session's observers) launches,
        feeds, and learns the port or the reason later."""
        self._process = self._ctx.Process(
            target=serve_live, name="mrfetch-live-view", daemon=True,
            args=(self.objects, self.participant_id, self.host, self.port, self.title, self.max_fps,
                  self._queue, self._replies))
        self._process.start()
        return self

    def _take_reply(self, timeout: float):
        """The child's next reply, or None after ``timeout``; the first ("port" or
        "error") is kept: :attr:`port`, :attr:`error`.  One reader at a time."""
        with self._reply_lock:
            try:
                kind, value = self._replies.get(timeout=max(0.0, timeout))
            except queue.Empty:
                return None
        if kind == "port":
            self.port = int(value)
            self._served.set()
        elif kind == "error":
            self.error = str(value)
            self._served.set()
        elif kind == "idle":
            self._idle.put(value)
        return kind, value

    def wait_started(self, timeout: float | None = None) -> "LiveView":
        """Waits until the launched child serves (``timeout``: ``start_timeout_s``); returns
        self.  RuntimeError with the reason when it cannot serve, ended, or took too long."""
        limit = self.start_timeout_s if timeout is None else timeout
        end = time.monotonic() + limit
        while not self._served.is_set():
            if self._take_reply(0.5) is None:
                if not self._process.is_alive() and not self._served.is_set():
                    raise RuntimeError(f"LiveView: the view's process ended (exit code "
                                       f"{self._process.exitcode}) before serving; see its stderr")
                if time.monotonic() > end and not self._served.is_set():
                    self._process.terminate()
                    raise RuntimeError(f"LiveView: the view did not start within {limit:.0f} s")
        if self.error:
            self._process.join(5)
            raise RuntimeError(f"LiveView: {self.error}")
        return self

    def wait_idle(self, timeout: float = 30.0) -> dict | None:
        """Blocks until everything queued so far is drawn; returns the view's state then
        (``t``, ``end_t``, ``top``: the most believed object, ``applied``, ``rejected``),
        or None on a timeout or when the view could not serve.  A view launched but not
        yet serving is waited for within the same ``timeout``."""
        self._queue.put(("idle", None))
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                value = self._idle.get_nowait()
            except queue.Empty:
                self._take_reply(min(0.5, end - time.monotonic()))  # an "idle" reply lands in _idle
                if self.error:
                    return None
                continue
            self.applied, self.rejected = value["applied"], value["rejected"]
            return value
        return None

    def close(self) -> None:
        """Stops the child (its server with it)."""
        if self._process is None:
            return
        self._queue.put(("stop", None))
        self._process.join(10)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(5)
        self._process = None


def serve_live(objects, participant_id, host, port, title, max_fps, updates, replies) -> None:
    """The child process of :class:`LiveView`: serves the page and applies the updates."""
    try:
        server = viser.ViserServer(host=host, port=port, verbose=False)
    except OSError as exc:
        replies.put(("error", f"cannot serve on {host}:{port}: {exc}"))
        return
    if port and server.get_port() != port:  # viser would move on to the next free port; we do not
        server.stop()
        replies.put(("error", f"port {port} on {host} is in use"))
        return
    timeline = RequestTimeline(objects, participant_id=participant_id, title=title)
    page = ViewerPage(server, timeline, title=title)
    replies.put(("port", server.get_port()))
    drawer = LiveDrawer(page, objects, participant_id, title)
    try:
        drawer.run(updates, replies, 1.0 / max_fps)
    finally:
        page.close()
        server.stop()


class LiveDrawer:
    """Applies LiveView's updates to a page's timeline and redraws (in the child)."""

    def __init__(self, page: ViewerPage, objects, participant_id: str, title: str):
        self.page, self.objects, self.participant_id, self.title = page, objects, participant_id, title
        self.applied = 0
        self.rejected = 0

    @property
    def timeline(self) -> RequestTimeline:
        return self.page.timeline

    def apply(self, kind: str, payload) -> None:
        tl = self.timeline
        if kind == "request":
            rid, target = payload
            title = f"{self.title}: {self.participant_id} request {rid}".strip()
            self.page.set_timeline(RequestTimeline(self.objects, participant_id=self.participant_id,
                                                   request_id=rid, target_id=target, title=title), title)
        elif kind == "row":
            tl.add_row(*payload)
        elif kind == "guess":
            tl.add_guess(Guess(**payload))
        elif kind == "answer":
            tl.answer(*payload)
        elif kind == "exclude":
            tl.exclude(*payload)

    def state(self) -> dict:
        tl = self.timeline
        top = tl.top(tl.beliefs[-1], 1)[0][0] if tl.beliefs else ""
        return {"t": self.page.t, "end_t": tl.end_t, "top": top, "applied": self.applied,
                "rejected": self.rejected}

    def run(self, updates, replies, period: float) -> None:
        last_draw, dirty = 0.0, False
        while True:
            try:
                items = [updates.get(timeout=period)]
            except queue.Empty:
                items = []
            while True:  # drain what is queued: one redraw for many rows
                try:
                    items.append(updates.get_nowait())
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
                    self.apply(kind, payload)
                    self.applied += 1
                    dirty = True
                except ValueError as exc:
                    self.rejected += 1
                    print(f"mrfetch live view: {kind} update dropped: {exc}", file=sys.stderr, flush=True)
            now = time.perf_counter()
            if dirty and (idle or now - last_draw >= period):
                self.page.refresh(follow=True)
                last_draw, dirty = now, False
            if idle:
                replies.put(("idle", self.state()))


class SessionView(LiveObserver):
    """``mrfetch live --view``: a :class:`~demo.live.session.LiveObserver` that feeds a
    :class:`LiveView`, started when the session's scene is known.  The live session calls
    it from its observers' thread, never from the filter's.  ``waypoints(oid, send)``
    gives a guess its planned joint waypoints (``PickWorker.publish_guess``); they are
    drawn evenly over the preview's [start, end] (the published guess carries no times)."""

    def __init__(self, *, host: str = "127.0.0.1", port: int = 8080, waypoints=None, say=print):
        self.host, self.port, self.waypoints, self.say = host, port, waypoints, say
        self.view: LiveView | None = None
        self._announcer: threading.Thread | None = None
        self._request = None
        self._answered_t = 0.0

    def session(self, participant_id: str, objects: list[dict]) -> None:
        # Launched, not waited for: the child takes seconds to serve (tens on a loaded
        # machine), and waiting here would hold up the observers' thread, so a short
        # session could end (and its observers be closed) before the page had a row.
        self.view = LiveView(objects, participant_id=participant_id, host=self.host, port=self.port).launch()
        self._announcer = threading.Thread(target=self._announce, name="mrfetch-live-view-start", daemon=True)
        self._announcer.start()

    def _announce(self) -> None:
        try:
            self.view.wait_started()
        except RuntimeError as exc:
            self.say(f"view: not served: {exc}")
        else:
            self.say(f"view: {self.view.url}")

    def wait_started(self, timeout: float = 120.0) -> "LiveView":
        """The session's LiveView once it serves (RuntimeError: it could not, or no
        session started within ``timeout``)."""
        end = time.monotonic() + timeout
        while self.view is None or self._announcer is None:
            if time.monotonic() > end:
                raise RuntimeError("SessionView: no session started")
            time.sleep(0.05)
        self._announcer.join(max(0.0, end - time.monotonic()))
        if self.view.error:
            raise RuntimeError(f"LiveView: {self.view.error}")
        if not self.view.served:
            raise RuntimeError(f"LiveView: the view did not start within {timeout:.0f} s")
        return self.view

    def row(self, request_id: int, t: float, row: dict, ids: list, belief) -> None:
        if request_id != self._request:
            self._request = request_id
            self.view.new_request(request_id)
        self.view.row(row, belief)

    def guess(self, request_id: int, attempt: int, preview) -> None:
        def send(waypoints):
            n = len(waypoints)
            times = np.linspace(0.0, max(preview.end - preview.start, 0.0), n) if n else ()
            self.view.guess(preview.object_id, preview.t, belief=preview.belief, voluntary=preview.voluntary,
                            motion_start_t=preview.start, waypoints=waypoints if n else np.zeros((0, 7)),
                            times=times)
        if self.waypoints is None:
            send([])
        else:
            self.waypoints(preview.object_id, send)

    def answer(self, request_id: int, preview, right: bool) -> None:
        self._answered_t = float(preview.answer_t)
        self.view.answer(preview.object_id, right, preview.answer_t)

    def exclude(self, request_id: int, object_id: str) -> None:
        self.view.exclude(object_id, self._answered_t)  # at the row where its "no" was heard

    def close(self) -> None:
        if self.view is not None:
            self.view.close()
