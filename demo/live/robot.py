"""The robot's side of ``mrfetch-live/1``: its ``mrfetch.robot`` events and the
robot that plans, renders and hands over off the filter's thread.

:class:`RobotEvents` publishes ``belief`` (at most BELIEF_MAX_HZ a second, the
five most likely objects), ``guess``, ``exclude``, ``handover`` and ``error`` and
prints a terminal line per event for the operator (belief lines at most once a
second).  :class:`PickWorker` owns the planner (PyBullet and OMPL, one thread):
it plans every block of the scene as soon as the session starts, so a commit
finds its cost (the same cached, deterministic plan ``interact`` uses) and its
waypoints ready, and renders previews when asked; the filter never waits for a
render or a plan (a commit waits only for a block not planned yet, in the first
seconds of a new scene).  :class:`LiveRobot` is the robot of
:func:`demo.loop.interactive.run_request` on top of it.
"""
from __future__ import annotations

import math
import queue
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from demo.live import lsl
from demo.loop.interactive_robot import PREVIEWS_ONLY, Robot
from demo.loop.robot_cost import PickCost, ScenePicks
from fusion.data.live_streams import BELIEF_MAX_HZ, BELIEF_TOP, ROBOT


def top_objects(ids, belief, n: int = BELIEF_TOP) -> list[list]:
    """The ``n`` most likely objects as [[object_id, p], ...], most likely first."""
    b = np.asarray(belief, float)
    order = np.argsort(-b, kind="stable")[:n]
    return [[ids[i], round(float(b[i]), 4)] for i in order]


class RobotEvents:
    """The ``mrfetch.robot`` outlet of ``participant_id`` (created on construction:
    make it only once the person's inlets are open, as the spec says), and the
    operator's terminal lines (``say``; None: stderr)."""

    def __init__(self, participant_id: str, say: Callable[[str], None] | None = None,
                 max_belief_hz: float = BELIEF_MAX_HZ):
        self.participant_id = participant_id
        self.outlet = lsl.outlet(ROBOT, participant_id)
        self.say = say or (lambda s: print(s, file=sys.stderr, flush=True))
        self.min_gap = 1.0 / max_belief_hz
        self._last_belief = -math.inf
        self._last_said = -math.inf
        self._lock = threading.Lock()  # the worker publishes guesses, the loop the rest
        self.sent: dict[str, int] = {}
        self.errors: list[str] = []
        self.on_error: Callable[[str], None] | None = None  # e.g. the session's viewers

    def _send(self, doc: dict) -> None:
        with self._lock:
            lsl.push_json(self.outlet, doc)
            self.sent[doc["event"]] = self.sent.get(doc["event"], 0) + 1

    def belief(self, request_id: int, t: float, ids, belief) -> bool:
        """Publishes the belief unless one went out less than 1/max_belief_hz ago; True when sent."""
        now = time.perf_counter()
        if now - self._last_belief < self.min_gap:
            return False
        self._last_belief = now
        top = top_objects(ids, belief)
        self._send({"event": "belief", "request_id": int(request_id), "t": round(float(t), 4), "top": top})
        if now - self._last_said >= 1.0:
            self._last_said = now
            self.say(f"  r{request_id} t={t:6.2f}  belief " + "  ".join(f"{o} {p:.2f}" for o, p in top[:3]))
        return True

    def guess(self, request_id: int, attempt: int, object_id: str, belief: float, start: float, end: float,
              waypoints) -> None:
        self._send({"event": "guess", "request_id": int(request_id), "attempt": int(attempt),
                    "object_id": object_id, "belief": round(float(belief), 4), "preview_start": round(start, 4),
                    "preview_end": round(end, 4), "waypoints": waypoints})
        self.say(f"  r{request_id} guess {attempt}: {object_id} (belief {belief:.2f}), preview "
                 f"{start:.2f}-{end:.2f} s, {len(waypoints)} waypoints")

    def exclude(self, request_id: int, object_id: str) -> None:
        self._send({"event": "exclude", "request_id": int(request_id), "object_id": object_id})
        self.say(f"  r{request_id} exclude {object_id}: the person said it was wrong")

    def handover(self, request_id: int, object_id: str) -> None:
        self._send({"event": "handover", "request_id": int(request_id), "object_id": object_id})
        self.say(f"  r{request_id} handover {object_id}")

    def error(self, message: str) -> None:
        self.errors.append(message)
        self._send({"event": "error", "message": message})
        self.say(f"  ERROR {message}")
        if self.on_error is not None:
            self.on_error(message)


class PickWorker:
    """The planner's thread for one scene (see the module docstring): ``cost``,
    ``execution_s`` (wait for the worker), ``publish_guess`` and ``render``
    (queued; the caller goes on).  ``renders``: a folder for the previews (None: no
    renders); ``warm``: plan every block at once (True), none (False) or those listed.
    Close it (or use it as a context manager) to write the pick costs back."""

    def __init__(self, objects, seed: int = 0, planning_time_s: float | None = None, cache: bool = True,
                 renders=None, threshold: float = 0.85, warm=True):
        self.objects = list(objects)
        self.seed, self.planning_time_s, self.cache = seed, planning_time_s, cache
        self.renders = Path(renders) if renders is not None else None
        self.threshold = threshold
        self._jobs: queue.Queue = queue.Queue()
        self._costs: dict[str, PickCost] = {}
        self._waypoints: dict[str, list] = {}
        self.failures: list[str] = []
        self._thread = threading.Thread(target=self._run, name="mrfetch-planner", daemon=True)
        self._thread.start()
        ids = [o["object_id"] for o in self.objects] if warm is True else list(warm or [])
        self._warmed = threading.Event()
        for oid in ids:
            self._jobs.put(("warm", oid, None))
        self._jobs.put(("warmed", "", None))

    def _run(self) -> None:
        picks = ScenePicks(self.objects, self.seed, self.planning_time_s, cache=self.cache)
        renderer = None
        try:
            while True:
                kind, oid, arg = self._jobs.get()
                if kind == "stop":
                    return
                if kind == "warmed":
                    self._warmed.set()
                    continue
                try:
                    if kind in ("warm", "cost"):
                        self._costs[oid] = picks.cost(oid)
                        plan = picks.plan(oid)  # the waypoints, ready for the guess
                        self._waypoints[oid] = plan.waypoints.round(5).tolist() if plan is not None else []
                        if arg is not None:
                            arg.set()
                    elif kind == "guess":
                        plan = picks.plan(oid)
                        arg(plan.waypoints.round(5).tolist() if plan is not None else [])
                    elif kind == "execution":
                        arg[1] = picks.execution_s(oid)
                        arg[0].set()
                    elif kind == "render":
                        if renderer is None:
                            renderer = Robot(picks, self.renders, PREVIEWS_ONLY, self.threshold)
                        preview, row, filt, target, stem = arg
                        for key, path in (renderer.on_commit(preview, row, filt, target, stem) or {}).items():
                            setattr(preview, key, path)
                except Exception as exc:  # noqa: BLE001 - reported to the operator, the session goes on
                    self.failures.append(f"{kind} {oid}: {type(exc).__name__}: {exc}")
                    if kind == "execution":
                        arg[1] = math.nan
                        arg[0].set()
                    elif kind == "cost" and arg is not None:
                        arg.set()
        finally:
            if renderer is not None:
                renderer.close()
            picks.close()

    def cost(self, oid: str) -> PickCost:
        c = self._costs.get(oid)
        if c is None:
            done = threading.Event()
            self._jobs.put(("cost", oid, done))
            done.wait()
            c = self._costs.get(oid)
            if c is None:
                raise RuntimeError(f"planning {oid} failed: {self.failures[-1] if self.failures else '?'}")
        return c

    def ready(self) -> bool:
        """Every block of the scene is costed."""
        return all(o["object_id"] in self._costs for o in self.objects)

    def wait_warm(self, timeout: float | None = None) -> bool:
        """Waits until the blocks to warm (``warm``) are planned; True when they are."""
        return self._warmed.wait(timeout)

    def execution_s(self, oid: str) -> float:
        slot = [threading.Event(), math.nan]
        self._jobs.put(("execution", oid, slot))
        slot[0].wait()
        return slot[1]

    def publish_guess(self, oid: str, send: Callable[[list], None]) -> None:
        """``send(waypoints)``: at once where the plan of ``oid`` is ready (the scene was
        planned ahead), else from the worker once it is."""
        wp = self._waypoints.get(oid)
        if wp is not None:
            send(wp)
        else:
            self._jobs.put(("guess", oid, send))

    def render(self, preview, row, ids, belief, target_id: str, stem: str) -> None:
        if self.renders is None:
            return
        snapshot = SimpleNamespace(object_ids_=list(ids), belief=np.array(belief, float))
        self._jobs.put(("render", preview.object_id, (preview, dict(row), snapshot, target_id, stem)))

    def close(self, cancel: bool = False) -> None:
        """Stops the planner's thread once it has done what is queued, or, with
        ``cancel``, once the job it is doing ends (the rest dropped: a Ctrl-C while the
        scene is planned ahead); the pick costs planned are written back either way."""
        if cancel:
            while True:
                try:
                    kind, _, arg = self._jobs.get_nowait()
                except queue.Empty:
                    break
                if kind in ("cost", "warm") and arg is not None:
                    arg.set()  # (nobody waits at a close; released all the same)
                elif kind == "execution":
                    arg[0].set()
        if self._thread.is_alive():
            self._jobs.put(("stop", "", None))
            self._thread.join()

    def __enter__(self) -> PickWorker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class LiveRobot:
    """The robot of :func:`~demo.loop.interactive.run_request` in a live session:
    costs from the worker, previews rendered by it off the loop's thread, and no
    handover when the request was interrupted (``person.interrupted``)."""

    def __init__(self, worker: PickWorker, person):
        self.worker, self.person = worker, person

    def cost(self, oid: str) -> PickCost:
        return self.worker.cost(oid)

    def on_commit(self, preview, row, filt, target_id: str, stem: str) -> dict:
        self.worker.render(preview, row, filt.object_ids_, filt.belief, target_id, stem)
        return {}

    def handover(self, preview, row, filt, target_id: str, stem: str) -> dict:
        if getattr(self.person, "interrupted", False):
            return {"success": False, "execution_s": math.nan}
        ex = self.worker.execution_s(preview.object_id)
        return {"success": math.isfinite(ex), "execution_s": ex}
