"""A live-loop session recorded for ``mrfetch view``: what ``interact --renders`` keeps.

:func:`demo.loop.interactive.run_request` runs with a simulated (or any) person and
keeps nothing of what the person did; this module records it.  A
:class:`SessionRecorder` is the loop's :class:`~demo.loop.interactive.RequestObserver`
for one person under one model: it keeps every fused row with the belief after it
and, when the person's requests are done (:meth:`SessionRecorder.finish`), writes a
session folder in the shape of a ``mrfetch demo`` folder, which ``mrfetch view``
reads with the demo's code path (:func:`demo.view.sources.demo_timeline`)::

    FOLDER/summary.json   demo's summary (demo/loop/session_report.py) with a "recorded"
                          entry in "session": the names of the two files below
    FOLDER/summary.md     the same with the previews embedded
    FOLDER/dataset/       the rows as the person produced them (mrfetch-dataset/1,
                          as ``mrfetch live --record`` writes: target and guesses labelled)
    FOLDER/beliefs.npz    "object_ids" and per request "r<request_id>": (rows, objects),
                          the belief after each row as the robot had it
    FOLDER/*_plan.npz     the planned pick of each attempt (copied from the renders)

A replayed demo's belief is recomputed by the view; a live session's cannot be (its
filter was fitted on another dataset, adapted online, and answered by the person),
so it is recorded.  Each write is atomic; ``finish`` runs also when a request fails
half-way, writing the requests completed.

``interact --renders DIR`` records every person under every model in
``DIR/MODEL/PARTICIPANT`` (:class:`SessionRecorderFactory`).
"""
from __future__ import annotations

import copy
import io
import shutil
from pathlib import Path

import numpy as np

from demo.loop.interactive import RequestObserver, RequestOutcome
from demo.loop.interactive_robot import PREVIEWS_ONLY, RenderConfig
from demo.loop.session import SessionResult
from demo.loop.session_report import write_summary
from fusion.data import atomic
from fusion.data.live_streams import label_rows, live_dataset
from fusion.data.writer import write_dataset

RECORDED_DATASET = "dataset"
RECORDED_BELIEFS = "beliefs.npz"


def belief_key(request_id: int) -> str:
    """The array of request ``request_id`` in beliefs.npz."""
    return f"r{int(request_id)}"


class SessionRecorder(RequestObserver):
    """Records one person's requests under one model (see the module docstring).
    Pass it as ``observer=`` of every request's ``run_request``, then call
    :meth:`finish` with the outcomes."""

    def __init__(self, folder, participant_id: str, model: str, objects, calibration=(), *,
                 threshold: float, seed: int = 0, config: RenderConfig = PREVIEWS_ONLY, meta: dict | None = None):
        self.folder = Path(folder)
        self.participant_id, self.model = participant_id, model
        self.objects = [dict(o) for o in objects]
        self.object_ids = [str(o["object_id"]) for o in self.objects]
        self.calibration = [dict(r) for r in calibration or ()]
        self.threshold, self.seed, self.config, self.meta = float(threshold), int(seed), config, dict(meta or {})
        self.rows: dict[int, list[dict]] = {}
        self.beliefs: dict[int, list[np.ndarray]] = {}

    def row(self, request_id: int, t: float, row: dict, belief) -> None:
        if request_id not in self.rows:  # a request run again (the same id) starts over
            self.rows[request_id], self.beliefs[request_id] = [], []
        self.rows[request_id].append(dict(row))
        self.beliefs[request_id].append(np.array(belief, dtype=float))

    def guess(self, request_id: int, attempt: int, preview) -> None:
        plan = Path(getattr(preview, "plan_npz", "") or "")
        if plan.name and plan.is_file() and plan.parent.resolve() != self.folder.resolve():
            self.folder.mkdir(parents=True, exist_ok=True)
            with atomic.replacing(self.folder / plan.name) as tmp:
                shutil.copyfile(plan, tmp)

    def finish(self, outcomes: list[RequestOutcome]) -> Path | None:
        """Writes the session folder for ``outcomes`` (the requests run, in order);
        returns it, or None when no request has a row."""
        done = [o for o in outcomes if self.rows.get(o.request_id)]
        if not done:
            return None
        self.folder.mkdir(parents=True, exist_ok=True)
        labelled = []
        for o in done:
            guesses = [(p.start, p.object_id) for p in o.previews]
            labelled += label_rows(self.rows[o.request_id], o.target_id or o.handed_over_id or "", guesses)
        ds = live_dataset(self.participant_id, self.objects, self.calibration, labelled, "event",
                          source=f"mrfetch interact {self.participant_id} {self.model}")
        write_dataset(ds, self.folder / RECORDED_DATASET)
        buf = io.BytesIO()
        np.savez_compressed(buf, object_ids=np.array(self.object_ids),
                            **{belief_key(o.request_id): np.vstack(self.beliefs[o.request_id]) for o in done})
        atomic.write_bytes(self.folder / RECORDED_BELIEFS, buf.getvalue())
        requests = []
        for o in done:
            r = copy.deepcopy(o)  # a copy: its plans are the folder's
            for a in r.previews:  # the plans as copied into the folder
                if a.plan_npz and (self.folder / Path(a.plan_npz).name).is_file():
                    a.plan_npz = str(self.folder / Path(a.plan_npz).name)
            requests.append(r)
        meta = {"threshold": self.threshold, "seed": self.seed, "dataset": str(self.folder / RECORDED_DATASET),
                **self.meta, "recorded": {"dataset": RECORDED_DATASET, "beliefs": RECORDED_BELIEFS}}
        session = SessionResult(self.participant_id, self.model, requests, self.folder, self.config, meta)
        write_summary(session, {o["object_id"]: o for o in self.objects})
        return self.folder


class SessionRecorderFactory:
    """``record_for(person, objects, model)`` of
    :func:`demo.loop.interactive_session.run_person`: a :class:`SessionRecorder` into
    ``out/MODEL/PARTICIPANT``; picklable, for joblib."""

    def __init__(self, out, threshold: float, config: RenderConfig = PREVIEWS_ONLY, meta: dict | None = None, *,
                 seed: int = 0, per_session: bool = True):
        self.out, self.threshold, self.config, self.meta = Path(out), float(threshold), config, dict(meta or {})
        self.seed, self.per_session = int(seed), per_session

    def folder(self, model: str, participant_id: str) -> Path:
        """``out/MODEL/PARTICIPANT``, or ``out`` itself without ``per_session`` (one
        person under one model: ``mrfetch demo --interactive``)."""
        return self.out / model / participant_id if self.per_session else self.out

    def __call__(self, person, objects, model: str) -> SessionRecorder:
        pid = person.participant_id
        return SessionRecorder(self.folder(model, pid), pid, model, objects, getattr(person, "calibration", None),
                               threshold=self.threshold, seed=self.seed, config=self.config, meta=self.meta)
