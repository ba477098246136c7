"""A session's summary: JSON (machine-readable), Markdown (with the previews
embedded) and the plain-text table printed per request.

JSON shape (docs/demo.md lists every key)::

    {"session": {...}, "totals": {...},
     "requests": [{"participant_id", "request_id", "target_id", "outcome",
                   "attempts": [{"object_id", "t", "belief", "voluntary", "correct",
                                 "planning_time_s", "duration_s", "joint_path_length_rad",
                                 "ee_path_length_m", "preview_png", ...}], ...}]}

Paths are written as the session wrote them (inside ``--out``).
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

from demo.loop.answer import EXPLICIT
from demo.loop.interactive import RequestOutcome
from demo.loop.session import SessionResult
from fusion.data import atomic
from fusion.evaluation.report import nan_to_none

SUMMARY_JSON = "summary.json"
SUMMARY_MD = "summary.md"

HEADER = ("#", "t (s)", "from onset (s)", "belief", "decision", "guess", "answer", "plan (ms)", "motion (s)",
          "joint (rad)", "ee (m)")


def _describe(objects: dict, oid: str) -> str:
    o = objects.get(oid)
    return f"{oid} ({o['colour']} {o['size']} {o['shape']})" if o else oid


SAID = "person said"  # the column of a live session (mrfetch demo --interactive)


def live(req: RequestOutcome) -> bool:
    """A request of a live session, where the person's answers were heard (a replayed
    recording answers explicitly, demo/participants/replay.py)."""
    return any(a.heard_from != EXPLICIT for a in req.previews)


def header(req: RequestOutcome) -> tuple[str, ...]:
    return HEADER + (SAID,) if live(req) else HEADER


def attempt_rows(req: RequestOutcome) -> list[tuple[str, ...]]:
    rows = []
    for i, a in enumerate(req.previews, 1):
        rows.append((str(i), f"{a.t:.2f}", f"{a.decision_time_s:.2f}", f"{a.belief:.3f}",
                     "voluntary" if a.voluntary else "forced", a.object_id, "right" if a.correct else "wrong",
                     f"{1000 * a.planning_time_s:.0f}", f"{a.duration_s:.2f}", f"{a.joint_path_length_rad:.2f}",
                     f"{a.ee_path_length_m:.3f}" + (f" [{a.plan_error}]" if a.plan_error else ""))
                    + ((f'"{a.said}"' if a.said else "-",) if live(req) else ()))
    return rows


def _text_table(header, rows) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]
    line = lambda cells: "  ".join(c.rjust(w) if j not in (4, 5, 6, 11) else c.ljust(w)  # noqa: E731
                                   for j, (c, w) in enumerate(zip(cells, widths)))
    return "\n".join([line(header), line(["-" * w for w in widths])] + [line(r) for r in rows])


def outcome_line(req: RequestOutcome) -> str:
    excluded = [a.object_id for a in req.previews if not a.correct]
    wrong = f"{req.n_wrong} wrong" + (f", excluded {', '.join(excluded)}" if excluded else "")
    parts = [f"outcome: {req.outcome}", f"{len(req.previews)} attempt(s), {wrong}",
             f"robot time {req.robot_time_s:.2f} s (wrong guesses {req.wrong_robot_time_s:.2f} s, "
             f"{req.wrong_ee_path_length_m:.2f} m)"]
    if req.execution:
        parts.append(f"pick {req.execution['reason']} in {req.execution['sim_time_s']:.2f} s")
    elif req.outcome == "pick_failed" and req.previews[-1].plan_error:
        parts.append(f"no plan for the right guess ({req.previews[-1].plan_error})")
    if req.return_home and "error" in req.return_home:
        parts.append(f"return home failed ({req.return_home['error']})")
    return "; ".join(parts)


def request_text(req: RequestOutcome, objects: dict | None = None) -> str:
    """The table printed after each request."""
    objects = objects or {}
    head = (f"{req.participant_id} request {req.request_id}: target {_describe(objects, req.target_id)}, "
            f"speech onset {req.onset_s:.2f} s, {req.end_t:.2f} s {'live' if live(req) else 'recorded'}")
    return "\n".join([head, _text_table(header(req), attempt_rows(req)) if req.previews else "(no guess)",
                      outcome_line(req)]) + "\n"


def totals(session: SessionResult) -> dict:
    reqs = session.requests
    n = len(reqs)
    n_att = sum(len(r.previews) for r in reqs)
    mean = (lambda xs: sum(xs) / n) if n else (lambda xs: math.nan)  # noqa: E731
    return {
        "n_requests": n,
        "n_attempts": n_att,
        "n_wrong": sum(r.n_wrong for r in reqs),
        "n_previews": sum(1 for r in reqs for a in r.previews if a.preview_png),
        "outcomes": {o: sum(r.outcome == o for r in reqs) for o in sorted({r.outcome for r in reqs})},
        "first_attempt_right": sum(bool(r.previews) and r.previews[0].correct for r in reqs),
        "mean_attempts": mean([len(r.previews) for r in reqs]),
        "robot_time_s": sum(r.robot_time_s for r in reqs),
        "wrong_robot_time_s": sum(r.wrong_robot_time_s for r in reqs),
        "wrong_ee_path_length_m": sum(r.wrong_ee_path_length_m for r in reqs),
        "clips": session.clips,
    }


def to_dict(session: SessionResult) -> dict:
    return {
        "session": {"participant_id": session.participant_id, "model": session.model, "out": str(session.out),
                    **session.meta},
        "totals": totals(session),
        "requests": [r.to_dict() for r in session.requests],
    }


def _json_default(x):
    if hasattr(x, "tolist"):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def markdown(session: SessionResult, objects: dict | None = None) -> str:
    objects = objects or {}
    doc = to_dict(session)
    tot = doc["totals"]
    s = doc["session"]
    lines = [f"# mrfetch demo: {session.participant_id}, {session.model or 'filter'}", "",
             (f"Dataset `{s['dataset']}`, threshold" if s.get("dataset") else "Threshold") + f" {s['threshold']:g}, planner seed "
             f"{s['seed']}.  {tot['n_requests']} request(s), {tot['n_attempts']} attempt(s) "
             f"({tot['n_wrong']} wrong), robot time {tot['robot_time_s']:.2f} s "
             f"(wrong guesses {tot['wrong_robot_time_s']:.2f} s, {tot['wrong_ee_path_length_m']:.2f} m of "
             "end-effector path).", ""]
    base = Path(session.out)
    rel = lambda p: os.path.relpath(p, base) if p else ""  # noqa: E731
    for req in session.requests:
        lines += [f"## Request {req.request_id}: target {_describe(objects, req.target_id)}", "",
                  "| " + " | ".join(header(req)) + " |", "|" + "---|" * len(header(req))]
        lines += ["| " + " | ".join(r) + " |" for r in attempt_rows(req)]
        lines += ["", outcome_line(req) + ".", ""]
        for i, a in enumerate(req.previews, 1):
            cap = f"attempt {i}: {a.object_id} ({'right' if a.correct else 'wrong'})"
            imgs = f"![{cap}]({rel(a.preview_png)})"
            if a.overview_png:
                imgs += f" ![{cap}, overview]({rel(a.overview_png)})"
            lines += [imgs, ""]
        if req.clip:
            lines += [f"Clip of the pick: [{rel(req.clip)}]({rel(req.clip)})", ""]
    return "\n".join(lines)


def remove_summary(out) -> None:
    """Removes the summary files of an earlier session in ``out``: while a new session
    runs (or after it was interrupted) they would describe previews that are gone."""
    for name in (SUMMARY_JSON, SUMMARY_MD):
        (Path(out) / name).unlink(missing_ok=True)


def write_summary(session: SessionResult, objects: dict | None = None) -> tuple[Path, Path]:
    """Writes summary.json and summary.md into the session folder, each atomically
    (beside, then renamed: a reader finds the whole file or none); returns their
    paths.  ``session.meta`` goes into the JSON's "session" object."""
    out = Path(session.out)
    js = atomic.write_text(out / SUMMARY_JSON,
                           json.dumps(nan_to_none(to_dict(session)), indent=2, default=_json_default) + "\n")
    md = atomic.write_text(out / SUMMARY_MD, markdown(session, objects) + "\n")
    return js, md
