"""What the browser view plays: one request on a time axis.

A :class:`RequestTimeline` holds a request's rows (what the person did), the
filter's belief after each row, and the robot's guesses with their planned
motions.  :meth:`RequestTimeline.frame` answers "what does the page show at request
time t" (the row in force, the arm's joints, the top beliefs, the fixation marks so
far); the viser scene (:mod:`demo.view.scene`) only draws frames.  Replays build a
whole timeline at once (:mod:`demo.view.sources`); the live view
(:mod:`demo.view.live`) grows one as rows arrive.  Nothing here imports viser, so the
model is tested in the default suite.

Robot motion on the time axis (docs/view.md):

- an attempt committed at ``t`` moves the arm from ``motion_start_t`` (the robot's
  start plus its planning time) along the planned waypoints for ``duration_s`` (the
  preview's virtual robot playing the motion), then holds the last waypoint until the
  answer;
- a wrong answer puts the arm back home; a right one executes the pick: the arm
  follows the same waypoints again from the answer (what ``planner.execute`` tracks in
  physics) and stays at the grasp.
"""
from __future__ import annotations

import bisect
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from fusion.data.head_pose import head_pose_from_row, ray_direction
from fusion.data.schema import row_flag, row_value
from planner import panda

HANDS = ("left", "right")
FIXATION_WINDOW_S = 3.0  # fixation marks older than this fade out of the scene
RAY_LENGTH_M = 1.6  # a ray that never meets the table is drawn this long


@dataclass
class Guess:
    """One attempt as the page shows it.  ``correct`` is None until answered (live);
    ``answer_t`` NaN until then.  ``waypoints`` (K, 7) at ``times`` (K,) from 0,
    ``ee_path`` (K, 3) the grasp point along them (empty when the pick could not be
    planned)."""

    object_id: str
    t: float
    belief: float = float("nan")
    voluntary: bool = True
    motion_start_t: float = float("nan")
    waypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ee_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    correct: bool | None = None
    answer_t: float = float("nan")

    def __post_init__(self):
        self.waypoints = np.asarray(self.waypoints, dtype=float).reshape(-1, 7)
        self.times = np.asarray(self.times, dtype=float).reshape(-1)
        self.ee_path = np.asarray(self.ee_path, dtype=float).reshape(-1, 3)
        if len(self.times) != len(self.waypoints):
            raise ValueError(f"guess of {self.object_id!r}: {len(self.waypoints)} waypoints but "
                             f"{len(self.times)} times")
        if len(self.times) and np.any(np.diff(self.times) < 0):
            raise ValueError(f"guess of {self.object_id!r}: waypoint times must not decrease")
        if math.isnan(self.motion_start_t):
            self.motion_start_t = float(self.t)

    @property
    def duration_s(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0

    @property
    def has_motion(self) -> bool:
        return len(self.times) > 0

    def pose_along(self, s: float) -> np.ndarray:
        """The arm's 7 joints ``s`` seconds into the planned motion (clamped at both ends),
        interpolated linearly between waypoints."""
        return np.array([np.interp(s, self.times, self.waypoints[:, j]) for j in range(7)])


@dataclass(frozen=True)
class Event:
    """A mark on the time slider: ``kind`` is one of EVENT_KINDS."""

    t: float
    kind: str
    object_id: str
    label: str


EVENT_KINDS = ("guess", "answer", "exclusion")


@dataclass(frozen=True)
class Frame:
    """What the page shows at request time ``t`` (see :meth:`RequestTimeline.frame`)."""

    t: float
    row: int  # index of the row in force (-1: before the first row)
    head: tuple[np.ndarray, np.ndarray] | None  # (position, unit facing direction); None: not tracked
    fingers: dict  # hand -> (tip, unit direction) for each hand that is pointing
    fixations: np.ndarray  # (n, 3) where recent fixation rays met the table
    speech: str
    belief: np.ndarray  # (N,) (uniform before the first row)
    arm: np.ndarray  # (7,) joints
    phase: str  # "home", "preview of oX", "executing the pick of oX", ...
    guess: Guess | None  # the attempt whose motion is shown, if any
    excluded: tuple[str, ...]


def table_hit(origin: np.ndarray, direction: np.ndarray) -> np.ndarray | None:
    """Where a ray meets the table top (z = 0), or None when it points away from it."""
    if direction[2] >= -1e-9:
        return None
    s = -origin[2] / direction[2]
    return origin + s * direction if s > 0 else None


def _vector(row: Mapping, prefix: str) -> np.ndarray:
    return np.array([row_value(row.get(f"{prefix}_{a}")) for a in "xyz"])


def row_head(row: Mapping) -> tuple[np.ndarray, np.ndarray] | None:
    """(head centre, facing ray) of a datapoints row, None when the head is not tracked."""
    pose = head_pose_from_row(row)
    if pose is None:
        return None
    xyz, _roll, pitch, yaw = pose
    return xyz, ray_direction(pitch, yaw)


def row_fingers(row: Mapping) -> dict:
    """hand -> (tip, unit direction) for the hands the tracker classifies as pointing."""
    out = {}
    for hand in HANDS:
        if not row_flag(row.get(f"{hand}_pointing")):
            continue
        tip, d = _vector(row, f"{hand}_tip"), _vector(row, f"{hand}_dir")
        n = float(np.linalg.norm(d))
        if np.all(np.isfinite(tip)) and np.isfinite(n) and n > 0:
            out[hand] = (tip, d / n)
    return out


def ray_end(origin: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """The drawn end of a ray: where it meets the table, else RAY_LENGTH_M along it."""
    hit = table_hit(origin, direction)
    return hit if hit is not None else origin + RAY_LENGTH_M * direction


class RequestTimeline:
    """One request on a time axis: objects, rows with the belief after each, guesses.

    ``objects`` are objects.csv rows (dicts with object_id, x, y, z, colour, shape,
    size, optional yaw).  Rows are appended in time order with :meth:`add_row`
    (``belief`` (N,) over ``object_ids`` in the objects' order); guesses with
    :meth:`add_guess`, answers with :meth:`answer`, exclusions with :meth:`exclude`.
    """

    def __init__(self, objects: Sequence[Mapping], *, participant_id: str = "", request_id: int | None = None,
                 target_id: str = "", title: str = "", threshold: float = float("nan")):
        self.objects = [dict(o) for o in objects]
        if not self.objects:
            raise ValueError("RequestTimeline: the scene has no objects")
        self.object_ids = [str(o["object_id"]) for o in self.objects]
        if len(set(self.object_ids)) != len(self.object_ids):
            raise ValueError("RequestTimeline: duplicate object_id in the scene")
        self.participant_id, self.request_id, self.target_id = participant_id, request_id, target_id
        self.title, self.threshold = title, threshold
        self.rows: list[dict] = []
        self.t: list[float] = []
        self.beliefs: list[np.ndarray] = []
        self.guesses: list[Guess] = []
        self.exclusions: list[tuple[float, str]] = []
        self._heads: list = []
        self._fix: list[tuple[float, np.ndarray]] = []  # (t, table point) of fixation rows

    # -- building ------------------------------------------------------------------
    def _check_id(self, object_id: str, what: str) -> str:
        if str(object_id) not in self.object_ids:
            raise ValueError(f"{what}: {object_id!r} is not in the scene ({', '.join(self.object_ids)})")
        return str(object_id)

    def add_row(self, row: Mapping, belief) -> None:
        """Appends a datapoints row (its ``t`` not before the previous row's) and the belief after it."""
        t = row_value(row.get("t"))
        if not math.isfinite(t):
            raise ValueError(f"RequestTimeline.add_row: the row has no finite t ({row.get('t')!r})")
        if self.t and t < self.t[-1]:
            raise ValueError(f"RequestTimeline.add_row: t={t} is before the previous row's {self.t[-1]}")
        b = np.array(belief, dtype=float).reshape(-1)
        if len(b) != len(self.object_ids):
            raise ValueError(f"RequestTimeline.add_row: belief has {len(b)} values for "
                             f"{len(self.object_ids)} objects")
        self.rows.append(dict(row))
        self.t.append(t)
        self.beliefs.append(b)
        head = row_head(row)
        self._heads.append(head)
        if head is not None and row_flag(row.get("head_fixation")):
            hit = table_hit(*head)
            if hit is not None:
                self._fix.append((t, hit))

    def add_guess(self, guess: Guess) -> Guess:
        self._check_id(guess.object_id, "RequestTimeline.add_guess")
        self.guesses.append(guess)
        return guess

    def answer(self, object_id: str, correct: bool, t: float) -> Guess:
        """The person's answer to the latest unanswered guess of ``object_id``."""
        oid = self._check_id(object_id, "RequestTimeline.answer")
        for g in reversed(self.guesses):
            if g.object_id == oid and g.correct is None:
                g.correct, g.answer_t = bool(correct), float(t)
                return g
        raise ValueError(f"RequestTimeline.answer: no unanswered guess of {oid!r}")

    def exclude(self, object_id: str, t: float) -> None:
        self.exclusions.append((float(t), self._check_id(object_id, "RequestTimeline.exclude")))

    # -- reading -------------------------------------------------------------------
    @property
    def start_t(self) -> float:
        return min(self.t[0], 0.0) if self.t else 0.0

    @property
    def end_t(self) -> float:
        """The last moment with something to show: the last row, or the end of the last motion."""
        ends = [self.t[-1]] if self.t else [0.0]
        for g in self.guesses:
            ends.append(g.motion_start_t + g.duration_s)
            if math.isfinite(g.answer_t):
                ends.append(g.answer_t + (g.duration_s if g.correct else 0.0))
        return float(max(ends))

    def row_index(self, t: float) -> int:
        """Index of the row in force at ``t`` (the last with row t <= t), -1 before the first."""
        return bisect.bisect_right(self.t, t) - 1

    def events(self) -> list[Event]:
        """Guesses, answers and exclusions in time order."""
        ev = []
        for i, g in enumerate(self.guesses, 1):
            kind = "voluntary" if g.voluntary else "forced"
            ev.append(Event(g.t, "guess", g.object_id, f"{i}: {g.object_id} ({kind})"))
            if g.correct is not None:
                ev.append(Event(g.answer_t, "answer", g.object_id, "yes" if g.correct else "no"))
        ev += [Event(t, "exclusion", oid, f"{oid} excluded") for t, oid in self.exclusions]
        return sorted(ev, key=lambda e: (e.t, EVENT_KINDS.index(e.kind)))

    def slider_marks(self) -> tuple[tuple[float, str], ...]:
        """The events as (t, label) marks, events at the same time joined into one label."""
        marks: dict[float, list[str]] = {}
        for e in self.events():
            marks.setdefault(round(e.t, 2), []).append(e.label)
        return tuple((t, " · ".join(labels)) for t, labels in marks.items())

    def excluded_at(self, t: float) -> tuple[str, ...]:
        return tuple(oid for te, oid in self.exclusions if te <= t)

    def arm_at(self, t: float) -> tuple[np.ndarray, str, Guess | None]:
        """(7 joints, phase, the guess being shown) at request time ``t``."""
        q, phase, shown = panda.HOME.copy(), "home", None
        for g in self.guesses:
            if not g.has_motion or t < g.motion_start_t:
                continue
            answered = math.isfinite(g.answer_t)
            if not answered or t < g.answer_t:
                q, phase, shown = g.pose_along(t - g.motion_start_t), f"preview of {g.object_id}", g
            elif g.correct:
                q, phase, shown = g.pose_along(t - g.answer_t), f"executing the pick of {g.object_id}", g
            # after a "no" nothing is set: the arm is home (guesses come in time order)
        return q, phase, shown

    def top(self, belief: np.ndarray, n: int = 5) -> list[tuple[str, float]]:
        """The ``n`` most believed objects (ties in scene order)."""
        order = np.argsort(-belief, kind="stable")[:n]
        return [(self.object_ids[i], float(belief[i])) for i in order]

    def describe(self, object_id: str) -> str:
        o = self.objects[self.object_ids.index(object_id)]
        return f"{o['colour']} {o['size']} {o['shape']}"

    def frame(self, t: float) -> Frame:
        """What the page shows at request time ``t``."""
        k = self.row_index(t)
        n = len(self.object_ids)
        if k < 0:
            head, fingers, speech, belief = None, {}, "", np.full(n, 1.0 / n)
        else:
            row = self.rows[k]
            head, fingers = self._heads[k], row_fingers(row)
            speech, belief = str(row.get("speech_text") or ""), self.beliefs[k]
        fix = [p for tf, p in self._fix if t - FIXATION_WINDOW_S <= tf <= t]
        arm, phase, shown = self.arm_at(t)
        return Frame(t=float(t), row=k, head=head, fingers=fingers,
                     fixations=np.array(fix).reshape(-1, 3), speech=speech, belief=belief, arm=arm,
                     phase=phase, guess=shown, excluded=self.excluded_at(t))
