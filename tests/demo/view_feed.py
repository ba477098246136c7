"""A synthetic request for the view's tests (not shipped): four blocks of four colours,
a person who looks at a block, points at it and says what it is, a belief that climbs,
a wrong guess (excluded) and a right one, each with a real plan from the planner.

``feed(view)`` plays the same request into a :class:`demo.view.live.LiveView`, as
``mrfetch live --view`` would.
"""
from __future__ import annotations

import math

import numpy as np

from demo.view.timeline import Guess, RequestTimeline
from planner import World, plan_pick
from robot_assets import catalog

OBJECTS = [
    {"object_id": "o00", "x": -0.10, "y": -0.16, "colour": "red", "shape": "brick", "size": "large"},
    {"object_id": "o01", "x": 0.06, "y": 0.12, "colour": "blue", "shape": "cube", "size": "large"},
    {"object_id": "o02", "x": 0.10, "y": -0.06, "colour": "green", "shape": "cylinder", "size": "large"},
    {"object_id": "o03", "x": -0.06, "y": 0.18, "colour": "yellow", "shape": "brick", "size": "large"},
]
for _o in OBJECTS:
    _o["z"] = catalog.centre_height(_o["shape"], _o["size"])
    _o["participant_id"] = "p00"
IDS = [o["object_id"] for o in OBJECTS]
TARGET, WRONG = "o02", "o01"
DT = 0.25
WRONG_T, RIGHT_T = 4.0, 7.5  # commits
# Rows every DT up to the right guess, then none until 10.5 s (event sampling: the person
# waits, nothing changes), so that while the right pick plays only the arm moves.
TIMES = [k * DT for k in range(int(RIGHT_T / DT) + 1)] + [10.5 + k * DT for k in range(6)]
WORDS = "i want the green round one".split()


def _aim(head, point):
    d = np.asarray(point, float) - np.asarray(head, float)
    return math.atan2(-d[2], math.hypot(d[0], d[1])), math.atan2(d[1], d[0])


def rows_and_beliefs() -> tuple[list[dict], list[np.ndarray]]:
    head = np.array(catalog.PARTICIPANT_HEAD)
    pos = {o["object_id"]: np.array([o["x"], o["y"], o["z"]]) for o in OBJECTS}
    rows, beliefs = [], []
    score = np.zeros(len(IDS))
    for k, t in enumerate(TIMES):
        looked = WRONG if t < 3.0 else TARGET  # first the blue cube, then the green cylinder
        pitch, yaw = _aim(head, pos[looked])
        pointing = 3.0 <= t < 9.0
        tip = head + np.array([0.35, 0.12, -0.25])
        d = pos[TARGET] - tip
        d = d / np.linalg.norm(d)
        words = WORDS[: max(0, min(len(WORDS), int((t - 1.0) / 0.8) + 1))] if t >= 1.0 else []
        row = {"participant_id": "p00", "request_id": 0, "t": t, "head_x": head[0], "head_y": head[1],
               "head_z": head[2], "head_roll": 0.0, "head_pitch": pitch, "head_yaw": yaw,
               "head_fixation": int(k % 4 != 0), "speaking": int(1.0 <= t < 6.0),
               "speech_text": " ".join(words), "target_id": TARGET, "wizard_guess_id": ""}
        for hand in ("left", "right"):
            on = pointing and hand == "left"
            for a, v in zip("xyz", tip if on else [math.nan] * 3):
                row[f"{hand}_tip_{a}"] = v
            for a, v in zip("xyz", d if on else [math.nan] * 3):
                row[f"{hand}_dir_{a}"] = v
            row[f"{hand}_pointing"] = int(on)
        rows.append(row)
        score[IDS.index(looked)] += 0.35
        if pointing:
            score[IDS.index(TARGET)] += 0.25
        b = np.exp(score - score.max())
        if t >= WRONG_T:
            b[IDS.index(WRONG)] = 0.0  # excluded at its commit
        beliefs.append(b / b.sum())
    return rows, beliefs


def plans(seed: int = 0) -> dict:
    with World(OBJECTS) as world:
        return {oid: plan_pick(world, oid, seed=seed) for oid in (WRONG, TARGET)}


def guesses(plan_of: dict) -> list[Guess]:
    out = []
    for oid, t, correct in ((WRONG, WRONG_T, False), (TARGET, RIGHT_T, True)):
        p = plan_of[oid]
        start = t + p.planning_time_s
        out.append(Guess(oid, t, belief=0.9, motion_start_t=start, waypoints=p.waypoints, times=p.times,
                         ee_path=p.ee_path, correct=correct, answer_t=start + p.duration_s))
    return out


def timeline(plan_of: dict) -> RequestTimeline:
    tl = RequestTimeline(OBJECTS, participant_id="p00", request_id=0, target_id=TARGET,
                         title="synthetic request (tests/demo/view_feed.py)")
    rows, beliefs = rows_and_beliefs()
    for r, b in zip(rows, beliefs):
        tl.add_row(r, b)
    for g in guesses(plan_of):
        tl.add_guess(g)
        if not g.correct:
            tl.exclude(g.object_id, g.t)
    return tl


def feed(view, plan_of: dict, upto: float = math.inf) -> None:
    """The synthetic request into a LiveView, in time order, up to request time ``upto``."""
    view.new_request(0, target_id=TARGET)
    rows, beliefs = rows_and_beliefs()
    gs = guesses(plan_of)
    for r, b in zip(rows, beliefs):
        if r["t"] > upto:
            break
        view.row(r, b)
        for g in gs:
            if g.t == r["t"]:
                view.guess(g.object_id, g.t, belief=g.belief, motion_start_t=g.motion_start_t,
                           waypoints=g.waypoints, times=g.times, ee_path=g.ee_path)
                if not g.correct:
                    view.exclude(g.object_id, g.t)
            if r["t"] - DT < g.answer_t <= r["t"]:
                view.answer(g.object_id, g.correct, g.answer_t)
