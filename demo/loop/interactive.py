"""The robot's one request loop (docs/interactive.md section 3; docs/architecture.md,
"The one loop"): ``mrfetch demo``, ``interact`` and ``live`` all run :func:`run_request`
with a participant (:mod:`demo.participants.protocol`), a filter, a robot and a commit
policy.  Per request::

    person.start(request_id, target)
    row -> checked (the reader's rules) -> fused by the filter -> commit? ->
    plan the pick -> person.show(guess, start, end) -> rows keep coming and are
    fused, no new decision -> the person's answer is heard (demo/loop/answer.py) ->
    wrong: the guess is excluded, listening goes on ... -> the person is done
    (next_row is None): the handover of a confirmed guess, or the person gave up.

Decisions read the rows and the person's answers only; ``target_id`` only scores the
guesses (``Preview.correct``) and the outcome.  :class:`InteractConfig` holds the loop's
settings: the forced decision (after a silence, or once at the end of a recording), the
first decision's earliest time, the planner seed and planning time.
"""
from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

import numpy as np

from demo.loop.answer import ANSWER_GRACE_S, AnswerListener, explicit_answer
from demo.loop.commit_policy import FORCED_AFTER_S, SilenceClock
from demo.participants.protocol_checks import (
    MAX_REQUEST_S,
    ParticipantError,
    check_row,
    person_calibration_table,
    show_preview,
    where,
)
from demo.participants.seeds import target_order
from fusion.data.rows import RowStream
from fusion.data.schema import row_flag
from fusion.filter.calibration import Calibration, CalibrationConfig, CalibrationFallbackWarning
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary

OUTCOMES = ("handed_over", "gave_up", "pick_failed")  # pick_failed: confirmed, but the pick could not be made


@dataclass(frozen=True)
class InteractConfig:
    """Settings of the live loop.

    forced_after_s : the forced decision's silence (None: never forced).
    after_onset : no decision before the person has started to speak (the robot
        answers a request; a guess before it would also make the time from speech
        onset meaningless).  False: decide from the first row, as the replay does.
    max_request_s : a request whose rows go on past this request time is an error
        (a participant must end a request: next_row returns None).
    seed : planner seed of every pick and carry.
    planning_time_s : robot time counted for planning a pick; None: the planning
        time measured when the pick was first planned (cached, so reruns agree).
    answer_grace_s : a preview unanswered this long after its end has no answer
        (demo/loop/answer.py): the robot notes it and waits for the person to speak.
    forced_at_end : when the person ends the request without a yes to any preview (and
        none awaits an answer), the robot makes one forced guess on the last belief:
        the paper's forced decision at the end of a recorded request (the replayed
        demo); a live person who ended the request gets none (False).
    """

    forced_after_s: float | None = FORCED_AFTER_S
    after_onset: bool = True
    max_request_s: float = MAX_REQUEST_S
    seed: int = 0
    planning_time_s: float | None = None
    answer_grace_s: float = ANSWER_GRACE_S
    forced_at_end: bool = False

    def __post_init__(self):
        if not self.answer_grace_s >= 0:
            raise ValueError(f"InteractConfig.answer_grace_s must be >= 0, got {self.answer_grace_s!r}")
        if self.forced_after_s is not None and not self.forced_after_s > 0:
            raise ValueError(f"InteractConfig.forced_after_s must be > 0 or None, got {self.forced_after_s!r}")
        if not self.max_request_s > 0:
            raise ValueError(f"InteractConfig.max_request_s must be > 0, got {self.max_request_s!r}")
        if self.seed < 0:
            raise ValueError(f"InteractConfig.seed must be >= 0, got {self.seed!r}")
        if self.planning_time_s is not None and not self.planning_time_s >= 0:
            raise ValueError(f"InteractConfig.planning_time_s must be >= 0, got {self.planning_time_s!r}")


@dataclass
class Preview:
    """One guess the robot showed: committed at row time ``t`` (row index ``row``) with
    belief ``belief``, planned from ``robot_start_t`` (the commit, or the end of the
    preview still playing for a guess forced at the end), previewed over [start, end],
    its answer heard at ``answer_t`` (NaN: never) as ``heard``.  ``correct`` scores it
    against the study's target (never read to decide); ``said`` is what the person said
    after it (the participant's own account where it keeps one, else the words heard),
    ``reaction`` the participant's label of what followed, where it gives one.  The
    robot's cost: ``planning_time_s``, ``duration_s`` (the preview's motion) and the
    path lengths; the files it rendered, if any; ``beliefs``: the top beliefs at the commit."""

    object_id: str
    t: float
    row: int
    belief: float
    voluntary: bool
    correct: bool
    planning_time_s: float
    duration_s: float
    joint_path_length_rad: float
    ee_path_length_m: float
    preview_png: str = ""
    overview_png: str = ""
    plan_npz: str = ""
    plan_error: str = ""
    planner: str = ""
    decision_time_s: float = 0.0  # from speech onset, clipped at 0
    robot_start_t: float = 0.0
    answer_t: float = math.nan
    beliefs: dict = field(default_factory=dict)
    said: str = ""
    start: float = math.nan
    end: float = math.nan
    reaction: str = ""
    heard: str = ""  # what the robot understood: "yes", "no", "" (no answer)
    heard_from: str = ""  # demo.loop.answer.EXPLICIT or SPEECH
    heard_words: str = ""  # the words it read the answer from
    no_answer_t: float = math.nan  # when the robot noted that no answer had come (then it waited)

    @property
    def robot_time_s(self) -> float:
        """Planning and preview motion."""
        return self.planning_time_s + self.duration_s


@dataclass
class RequestOutcome:
    participant_id: str
    request_id: int
    target_id: str
    outcome: str
    previews: list[Preview]
    onset_s: float  # speech onset (first row whose speaking is set, as the evaluation's)
    end_t: float  # t of the request's last row
    n_rows: int
    execution_s: float = 0.0  # the handover's simulated time
    handover_end_t: float = math.nan
    execution: dict | None = None  # planner.ExecutionResult fields when executed in physics
    return_home: dict | None = None  # the arm's way home after a physical handover
    clip: str = ""
    wall_s: float = 0.0  # the request's wall time

    @property
    def handed_over(self) -> bool:
        return self.outcome == "handed_over"

    @property
    def time_to_handover_s(self) -> float:
        """From speech onset to the end of the handover (NaN unless handed over)."""
        return self.handover_end_t - self.onset_s if self.handed_over else math.nan

    @property
    def decision_time_first_s(self) -> float:
        """First commit, from speech onset, clipped at 0 (NaN without a commit)."""
        return self.previews[0].decision_time_s if self.previews else math.nan

    @property
    def n_wrong(self) -> int:
        return sum(not p.correct for p in self.previews)

    @property
    def robot_time_s(self) -> float:
        """Planning and preview motion of every guess, plus the handover's execution."""
        return sum(p.robot_time_s for p in self.previews) + self.execution_s

    @property
    def wrong_robot_time_s(self) -> float:
        return sum(p.robot_time_s for p in self.previews if not p.correct)

    @property
    def wrong_ee_path_length_m(self) -> float:
        return sum(p.ee_path_length_m for p in self.previews if not p.correct)

    def motion(self) -> dict[str, float]:
        """What the robot spent: ``robot_motion_s`` (:attr:`robot_time_s`), and on the
        wrong guesses ``wrong_motion_s`` (planning + motion) and ``wrong_ee_path_m``."""
        return {"robot_motion_s": self.robot_time_s, "wrong_motion_s": self.wrong_robot_time_s,
                "wrong_ee_path_m": self.wrong_ee_path_length_m}

    @property
    def handed_over_id(self) -> str | None:
        """The block handed over (the confirmed preview's), None unless handed over."""
        return self.previews[-1].object_id if self.handed_over and self.previews else None

    def record(self) -> dict:
        """This request's ``per_request`` entry of ``interact``'s and ``live``'s JSON: what
        happened, in the person's terms (docs/interactive.md)."""
        tth = self.time_to_handover_s
        return {"participant_id": self.participant_id, "request_id": self.request_id, "outcome": self.outcome,
                "attempts": len(self.previews), "wrong_attempts": self.n_wrong,
                "handed_over_id": self.handed_over_id, "time_to_handover": None if math.isnan(tth) else tth}

    def to_dict(self) -> dict:
        """Everything about the request (the demo's summary.json, docs/demo.md)."""
        return {"participant_id": self.participant_id, "request_id": self.request_id, "target_id": self.target_id,
                "outcome": self.outcome, "attempts": [asdict(p) for p in self.previews],
                "n_attempts": len(self.previews), "n_wrong": self.n_wrong, "onset_s": self.onset_s,
                "end_t": self.end_t, "n_rows": self.n_rows,
                "decision_time_s": self.previews[-1].decision_time_s if self.previews else None,
                "decision_time_first_s": self.decision_time_first_s, "robot_time_s": self.robot_time_s,
                "wrong_robot_time_s": self.wrong_robot_time_s, "wrong_ee_path_length_m": self.wrong_ee_path_length_m,
                "execution_s": self.execution_s, "handover_end_t": self.handover_end_t,
                "time_to_handover_s": self.time_to_handover_s, "execution": self.execution,
                "return_home": self.return_home, "clip": self.clip, "wall_s": self.wall_s}


# ----------------------------------------------------------------------------- the person's table

def person_calibration(person, config: CalibrationConfig = CalibrationConfig()) -> Calibration:
    """The person's Calibration, fitted on their calibration rows (checked as
    calibration.csv would be); modalities without enough rows fall back to geometry,
    said in one warning for the person (Calibration.fit warns per modality)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CalibrationFallbackWarning)
        cal = Calibration(config).fit(person_calibration_table(person), person.participant_id)
    fallback = [w for w in caught if issubclass(w.category, CalibrationFallbackWarning)]
    for w in caught:
        if w not in fallback:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if fallback:
        modalities = [m for m, f in cal.fallback_.items() if f]
        why = "no calibration rows" if person_calibration_table(person) is None else "too few calibration points"
        warnings.warn(f"participant {person.participant_id!r}: {why}; {', '.join(modalities)} fall back to the "
                      "geometric ray on the table", CalibrationFallbackWarning, stacklevel=2)
    return cal


# ----------------------------------------------------------------------------- one request

class RequestObserver:
    """What :func:`run_request` tells an observer (``observer=``), e.g. the live robot's
    event stream and a viewer: every fused row with the belief after it, every preview
    shown, every answer heard, every exclusion.  Methods do nothing here; override the
    ones needed.  They run on the loop's thread: keep them short."""

    def row(self, request_id: int, t: float, row: dict, belief) -> None:
        pass

    def guess(self, request_id: int, attempt: int, preview: Preview) -> None:
        pass

    def answer(self, request_id: int, preview: Preview, right: bool) -> None:
        pass

    def exclude(self, request_id: int, object_id: str) -> None:
        pass


NO_OBSERVER = RequestObserver()


def _reaction_of(person) -> tuple[str, str]:
    """What the participant itself says it said and did after the last preview, if it
    keeps an account (the simulated people do: ``last_reaction``); ("", "") otherwise."""
    r = getattr(person, "last_reaction", None)
    if isinstance(r, Mapping):
        return str(r.get("said") or ""), str(r.get("then") or "")
    return "", ""


def run_request(person, filt, robot, policy, *, request_id: int, target_id: str,
                config: InteractConfig = InteractConfig(), previous_target: str | None = None,
                vocabulary: Vocabulary | None = None, observer: RequestObserver | None = None) -> RequestOutcome:
    """One live request (see the module docstring).  ``filt`` is a BeliefFilter on
    the person's table, ``robot`` costs commits (``cost(oid)``), may render them
    (``on_commit``) and hands over (``handover``), ``policy`` decides voluntary commits;
    ``previous_target`` is the block handed over in the person's previous request
    (what "the same as before" means to the filter); ``vocabulary`` reads the person's
    answers (default: the filter's); ``observer`` (a :class:`RequestObserver`) is told
    of rows, previews, answers and exclusions.  ``target_id`` is told to the person and
    kept for scoring; no decision reads it."""
    obs = observer or NO_OBSERVER
    pid = person.participant_id
    person.start(request_id, target_id)
    filt.reset(previous_target=previous_target)
    ids = filt.object_ids_
    if target_id and target_id not in ids:  # "": a live request whose target nobody told the robot
        raise ValueError(f"{where(person, request_id)}: target {target_id!r} is not on the table")
    vocabulary = vocabulary if vocabulary is not None else getattr(filt, "vocabulary", DEFAULT_VOCABULARY)
    stream = RowStream(pid, request_id, ids)
    clock = SilenceClock(config.forced_after_s)
    needs_cost = getattr(policy, "needs_cost", False)
    previews: list[Preview] = []
    listener: AnswerListener | None = None  # the last preview's, until it is answered or another is shown
    confirmed: Preview | None = None  # the person said yes: they are about to end the request
    free_at = -math.inf  # no decision before the preview is over
    refused = ""  # a preview the person refused (they were ending the request)
    onset = math.nan
    row = None
    text, speaking = "", False
    k = -1

    def hear(t: float, row: dict) -> str | None:
        """The answer to the last preview ("yes", "no"), if it comes at this row."""
        nonlocal confirmed
        heard = listener.observe(t, row, explicit_answer(person, request_id, t))
        shown = previews[-1]
        if heard is not None:
            shown.answer_t, shown.heard, shown.heard_from = t, heard, listener.source
            shown.heard_words = listener.words
            obs.answer(request_id, shown, heard == "yes")
            if heard == "yes":
                confirmed = shown
            else:
                filt.exclude(shown.object_id)
                obs.exclude(request_id, shown.object_id)
        elif not math.isnan(listener.no_answer_t) and math.isnan(shown.no_answer_t):
            shown.no_answer_t = listener.no_answer_t  # the robot says so, and waits
        return heard

    def commit(t: float, row: dict, top: int, belief: float, voluntary: bool, robot_start: float) -> bool:
        """Plans, renders and shows the guess ``ids[top]``; False if the person refused it."""
        nonlocal listener, free_at, refused
        oid = ids[top]
        if previews:  # the previous preview's answer, now complete
            _close(previews[-1], person, listener, text)
        cost = robot.cost(oid)
        start = robot_start + cost.planning_time_s
        end = start + cost.duration_s
        p = Preview(oid, t, k, belief, voluntary, oid == target_id, cost.planning_time_s, cost.duration_s,
                    cost.joint_path_length_rad, cost.ee_path_length_m, plan_error=cost.reason,
                    robot_start_t=robot_start, start=start, end=end)
        for key, path in (robot.on_commit(p, row, filt, target_id, f"{pid}_r{request_id}_a{len(previews) + 1}")
                          or {}).items():
            setattr(p, key, path)  # preview_png, overview_png, plan_npz
        refused = show_preview(person, request_id, t, oid, start, end)
        if refused:  # no preview, no more decisions: the rows run out
            free_at = math.inf
            return False
        previews.append(p)
        obs.guess(request_id, len(previews), p)
        listener = AnswerListener(start, text, speaking, end=end, vocabulary=vocabulary, grace_s=config.answer_grace_s)
        free_at = end
        hear(t, row)  # an explicit answer may come at once (a replayed recording knows its target)
        return True

    while True:
        raw = person.next_row()
        if raw is None:
            break
        k += 1
        row = check_row(stream, person, request_id, raw, config.max_request_s,
                        f" (after a preview was refused: {refused})" if refused else "")
        t = row["t"]
        b = filt.step(row)
        obs.row(request_id, t, row, b)
        if math.isnan(onset) and row["speaking"] != 0:  # as fusion.filter.prepare.speech_onsets
            onset = t
        clock.observe(t, row)
        text, speaking = row["speech_text"], row_flag(row["speaking"])
        if listener is not None and listener.answer is None:
            if hear(t, row) == "no":
                b = filt.belief  # renormalised by the exclusion
            if listener.waiting and not (listener.overdue(t) and clock.due(t)):
                continue  # no decision while the answer may still come (forced: only once overdue)
        if confirmed is not None or t < free_at or (config.after_onset and math.isnan(onset)):
            continue
        if not filt.active_.any():
            continue
        top = int(np.argmax(b))
        busy = robot.cost(ids[top]).busy_s if needs_cost else math.nan
        voluntary = policy.commit(top, float(b[top]), clock.silent_s(t), busy, len(previews))
        if voluntary or clock.due(t):
            commit(t, row, top, float(b[top]), voluntary, t)

    if row is None:
        raise ParticipantError(f"{where(person, request_id)}: the request ended before its first row")
    forced = filt.forced() if config.forced_at_end and confirmed is None and not refused else None
    if forced is not None and (listener is None or listener.answer is not None):
        commit(row["t"], row, ids.index(forced[0]), forced[1], False, max(row["t"], free_at))
    if previews:
        _close(previews[-1], person, listener, text)
    end_t = row["t"]
    onset = 0.0 if math.isnan(onset) else onset  # never spoke: the onset is the start
    for p in previews:
        p.decision_time_s = max(0.0, p.t - onset)
    # Without a yes the robot hands nothing over: the person gave up, or it missed their yes.
    outcome = RequestOutcome(pid, int(request_id), target_id, "gave_up", previews, onset, end_t, k + 1)
    if confirmed is not None:
        hand = robot.handover(confirmed, row, filt, target_id, f"{pid}_r{request_id}")
        outcome.execution = hand.get("execution")
        outcome.return_home = hand.get("return_home")
        outcome.clip = hand.get("clip", "")
        if hand["success"]:
            outcome.outcome = "handed_over"
            outcome.execution_s = float(hand["execution_s"])
            outcome.handover_end_t = max(end_t, confirmed.end) + outcome.execution_s
        else:
            outcome.outcome = "pick_failed"
        temporal = getattr(filt, "temporal", None)
        if temporal is not None:
            temporal.resolve(confirmed.object_id)  # online adaptation (a no-op without OA)
    return outcome


def _close(p: Preview, person, listener: AnswerListener | None, text: str) -> None:
    said, then = _reaction_of(person)
    p.said = said or (listener.said(text) if listener is not None and listener.onset else "")
    p.reaction = then


# ----------------------------------------------------------------------------- one person

def draw_targets(object_ids, n: int, seed: int) -> list[str]:
    """Targets in performed order when the participant gives none: the simulated
    study's rule (shuffled passes over the table, never the same block twice in a
    row), seeded by ``seed``."""
    return target_order(np.random.default_rng(seed), list(object_ids), n)


def person_targets(person, objects, n: int, seed: int) -> list[str]:
    """The blocks person asks for: the participant's own order where it has one (a
    ``targets(n)`` method, as the simulated people and the replayed ones have),
    else :func:`draw_targets`."""
    ids = [o["object_id"] for o in objects]
    own = getattr(person, "targets", None)
    if callable(own):
        out = [str(x) for x in own(n)]
        if len(out) < n:
            raise ParticipantError(f"participant {person.participant_id}: targets({n}) gave only {len(out)}")
        bad = [x for x in out if x not in ids]
        if bad:
            raise ParticipantError(f"participant {person.participant_id}: targets({n}) names blocks not on the "
                                   f"table: {bad}")
        return out[:n]
    return draw_targets(ids, n, seed)
