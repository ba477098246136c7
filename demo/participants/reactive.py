"""Simulated people who react to the robot: the :class:`~demo.participants.protocol.Participant`
protocol implemented by the simulator's people.

``make_participant(index, seed)`` is participant ``index`` (0-based: p01 is 0)
of the study ``mrfetch simulate --seed SEED`` writes: the same person, scene
and calibration; ``targets(index, seed, n)`` the blocks that study asks them
for, in order.  A request is built phase by phase (docs/simulator.md,
"Reactive people"):

- *request*: the person searches visually, then says their request, with the
  paper's patterns time-locked to its words, and waits;
- *repeat*: no preview ``reaction.repeat_after`` s after their last word: they
  repeat or clarify (more attributes, the patterns again) and wait again;
- *clarification*: a wrong preview: the person looks at the previewed block,
  says "no not that one" and clarifies;
- *confirmation*: a right preview: they look at it, say "yes ..." and the
  request ends ``reaction.end_delay`` after "yes" is recognised;
- *give_up*: at the ``reaction.give_up_wrong``-th wrong preview, or when a
  repeat or a clarification would start after ``reaction.give_up_after`` s,
  they say "never mind" and the request ends (outcome ``gave_up``).

Each phase draws from its own seeds (request seed, phase number), so a phase
does not depend on what was planned after it and then dropped: ``show``
replaces everything after its ``start`` (never before the last row returned)
with the reaction, and the same calls give the same behaviour whatever the
sampling.  Rows are sampled from the behaviour lazily, in time order, a chunk
at a time (rows up to the start of the latest planned phase are final unless a
preview comes).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from demo.participants import utterances as sp
from demo.participants.behaviour import (
    Event,
    RequestTimeline,
    Scene,
    accidental_pointing,
    fill_head,
    flag_head,
    flag_pointing,
    head_drift,
    head_flag_intervals,
    lay_out,
    lognormal,
    loss_intervals,
    offset_aims,
    plan_intended,
    pointing_flag_intervals,
    rest_pose,
    rnd,
)
from demo.participants.person import sample_person
from demo.participants.sampling import live_times, row_value
from demo.participants.scene import make_scene
from demo.participants.seeds import (
    CALIBRATION_STREAM,
    FIRST_PHASE_STREAM,
    NOISE_STREAM,
    PERSON_STREAM,
    REQUEST_LEVEL_STREAM,
    SCENE_STREAM,
    TRACKING_STREAM,
    child_seed,
    participant_id,
    participant_seed,
    PhaseStreams,
    request_seed,
    study_targets,
)
from demo.participants.sensors import calibration_columns, datapoint_columns
from demo.participants.simulation_config import LIVE_REACTION, SimulationConfig, SpeechConfig
from fusion.data.schema import CALIBRATION_COLUMNS, DATAPOINT_COLUMNS

SPOKEN = ("request", "repeat", "clarification")  # utterances that ask for the block
ENDING = ("confirmation", "give_up")
OUTCOMES = ("confirmed", "gave_up")
def make_participant(index: int, seed: int) -> ReactivePerson:
    """Participant ``index`` (0-based) of ``mrfetch simulate --seed SEED`` with the
    default simulator parameters (the protocol's factory): the same person, table,
    calibration, targets and first round; their answers to previews are heard as
    people's are in a live session (``LIVE_REACTION``: misrecognised, sometimes late)."""
    return ReactivePerson(index, seed, SimulationConfig(reaction=LIVE_REACTION))


# The share of rounds with a spatial phrase true of the target that
# make_spatial_participant's people use (``simulate --spatial-share 0.5``'s).
SPATIAL_SHARE = 0.5


def make_spatial_participant(index: int, seed: int) -> ReactivePerson:
    """Participant ``index`` of ``mrfetch simulate --seed SEED --spatial-share 0.5``:
    people who say a true spatial phrase in half of their rounds (``interact
    --person-model demo.participants.reactive:make_spatial_participant``)."""
    return ReactivePerson(index, seed, SimulationConfig(speech=SpeechConfig(spatial_share=SPATIAL_SHARE)))


def targets(index: int, seed: int, n: int, config: SimulationConfig | None = None) -> list[str]:
    """The first ``n`` targets the simulated study asks participant ``index`` for."""
    return ReactivePerson(index, seed, config).targets(n)


@dataclass
class _Phase:
    index: int
    kind: str  # "request", "repeat", "clarification", "confirmation", "give_up"
    start: float
    end: float  # planned: when the person would repeat (or the request's end for an ending phase)
    word0: int  # index of its first word
    recogniser: sp.Recogniser  # the recogniser before this phase's words (restored when cut)
    hearing: object  # the SpeechConfig its words are heard with


@dataclass
class _Request:
    request_id: int
    target_id: str
    target: int
    prev: int | None
    seed: np.random.SeedSequence
    onset: float  # speech onset of the request
    losses: dict
    drift: dict
    rest: dict
    noise: np.random.Generator
    recogniser: sp.Recogniser
    words: list = field(default_factory=list)
    utterances: list = field(default_factory=list)
    head: list = field(default_factory=list)
    pointing: dict = field(default_factory=lambda: {"left": [], "right": []})
    patterns: list = field(default_factory=list)
    phases: list = field(default_factory=list)
    shows: list = field(default_factory=list)  # dicts: object_id, start, end
    reactions: list = field(default_factory=list)
    end: float | None = None
    outcome: str | None = None
    last_t: float | None = None  # t of the last row returned (as returned: rounded)
    last_raw_t: float = -1.0  # ... and before rounding
    rows: deque = field(default_factory=deque)  # (t, row) sampled, not yet returned
    rows_until: float = -1.0  # rows up to this time are in ``rows`` or returned
    done: bool = False


class ReactivePerson:
    """One simulated participant who reacts to the robot's previews.

    Besides the protocol (participant_id, objects, calibration, start,
    next_row, show) it exposes what happened, for tables and the simulated
    wizard: ``outcome`` (None while the request goes on, then "confirmed" or
    "gave_up"), ``reactions`` (one dict per preview: object, start, end,
    right, look onset, the words said and when, what followed),
    ``last_reaction``, ``utterances`` (kind, words, when each was heard),
    ``rounds`` (previews so far), ``next_time()`` (the t of the row
    ``next_row`` would return), and ``timeline()`` / ``truth()`` (the
    behaviour so far, in the shape of truth.json).
    """

    def __init__(self, index: int, seed: int = 0, config: SimulationConfig | None = None):
        self.config = cfg = config if config is not None else SimulationConfig()
        self.index, self.seed = int(index), int(seed)
        self.participant_id = participant_id(self.index)
        ps = participant_seed(seed, index)
        self._participant_seed = ps
        self.person = sample_person(np.random.default_rng(child_seed(ps, PERSON_STREAM)), self.participant_id,
                                    cfg.person, cfg.patterns)
        self.objects = make_scene(np.random.default_rng(child_seed(ps, SCENE_STREAM)), self.participant_id,
                                  cfg.scene.n_objects, cfg.scene.copies)
        self.scene = Scene(self.objects)
        self._calibration_columns = None
        self._calibration_rows = None
        self._prev_target: int | None = None
        self._req: _Request | None = None

    # ------------------------------------------------------------------ the study
    def request_seed(self, request_id: int) -> np.random.SeedSequence:
        return request_seed(self.seed, self.index, request_id)

    def targets(self, n: int) -> list[str]:
        return study_targets(self.scene.ids, n, self.seed, self.index)

    def calibration_columns(self) -> dict:
        """This person's calibration.csv as columns (arrays), as simulate writes them."""
        if self._calibration_columns is None:
            rng = np.random.default_rng(child_seed(self._participant_seed, CALIBRATION_STREAM))
            self._calibration_columns = calibration_columns(rng, self.person, self.config)
        return self._calibration_columns

    @property
    def calibration(self) -> list[dict]:
        if not self.config.calibration:
            return []
        if self._calibration_rows is None:
            cols = self.calibration_columns()
            self._calibration_rows = [{name: row_value(cols[name][i], name, kind, self.config.output)
                                       for name, kind, _ in CALIBRATION_COLUMNS} for i in range(len(cols["t"]))]
        return self._calibration_rows

    # ------------------------------------------------------------------ the protocol
    def start(self, request_id: int, target_id: str) -> None:
        if target_id not in self.scene.index:
            raise ValueError(f"{self.participant_id}: no block {target_id!r} on the table "
                             f"({', '.join(self.scene.ids)})")
        cfg = self.config
        rs = request_seed(self.seed, self.index, request_id)
        rng = np.random.default_rng(child_seed(rs, REQUEST_LEVEL_STREAM))
        pc = cfg.person
        onset = max(pc.onset_min, float(self.person.onset_delay * np.exp(rng.normal(0.0, pc.onset_jitter_sigma))))
        drift = head_drift(rng, cfg)
        rest = {s: rest_pose(rng, s, cfg) for s in ("left", "right")}
        rt = np.random.default_rng(child_seed(rs, TRACKING_STREAM))
        tc = cfg.tracking
        horizon = cfg.reaction.give_up_after + 60.0  # no request lasts longer
        losses = {"head": loss_intervals(rt, horizon, tc.head_loss_rate, tc.head_loss_median, tc.loss_sigma)}
        for s in ("left", "right"):
            losses[s] = loss_intervals(rt, horizon, tc.hand_loss_rate, tc.hand_loss_median, tc.loss_sigma)
        target = self.scene.index[target_id]
        self._req = _Request(int(request_id), target_id, target, self._prev_target, rs, onset, losses, drift, rest,
                             np.random.default_rng(child_seed(rs, NOISE_STREAM)),
                             sp.Recogniser(None, cfg.speech))
        self._prev_target = target
        self._plan("request", 0.0)

    def next_row(self) -> dict | None:
        req = self._need_request()
        if not req.rows:
            self._fill_rows()
        if not req.rows:
            req.done = True
            return None
        raw_t, row = req.rows.popleft()
        req.last_t, req.last_raw_t = row["t"], raw_t
        return row

    def show(self, object_id: str, start: float, end: float) -> None:
        req = self._need_request()
        start, end = float(start), float(end)
        if object_id not in self.scene.index:
            raise ValueError(f"show: no block {object_id!r} on {self.participant_id}'s table")
        if not (np.isfinite(start) and np.isfinite(end)) or end < start:
            raise ValueError(f"show: the preview must be a finite interval with end >= start, got [{start}, {end}]")
        if req.last_t is not None and start < req.last_t:
            raise ValueError(f"show: the preview starts at t={start:g}, before the last row returned "
                             f"(t={req.last_t:g}); a preview can start at the latest row's t or later")
        if req.shows and start < req.shows[-1]["start"]:
            raise ValueError(f"show: the preview starts at t={start:g}, before the previous preview "
                             f"(t={req.shows[-1]['start']:g})")
        if req.done or (req.end is not None and start >= req.end):
            raise ValueError(f"show: request {req.request_id} of {self.participant_id} is over "
                             f"(it ended at t={req.end:g}); start() the next one")
        start = rnd(start)
        last = req.phases[-1]
        if last.kind in ENDING and req.words[last.word0].start < start:
            # already saying "yes" (or "never mind"): the preview changes nothing
            req.reactions.append({"object_id": object_id, "start": start, "end": rnd(end),
                                  "right": object_id == req.target_id, "look_onset": None, "said": "",
                                  "said_at": None, "then": "ignored"})
            return
        self._cut(start)
        req.shows.append({"object_id": object_id, "start": start, "end": rnd(end)})
        right = object_id == req.target_id
        n_wrong = sum(1 for r in req.reactions if not r["right"] and r["said"])
        if right:
            kind = "confirmation"
        elif n_wrong + 1 >= self.config.reaction.give_up_wrong:
            kind = "give_up"
        else:
            kind = "clarification"
        self._plan(kind, start, shown=self.scene.index[object_id])

    # ------------------------------------------------------------------ what happened
    @property
    def outcome(self) -> str | None:
        return None if self._req is None else self._req.outcome

    @property
    def reactions(self) -> list[dict]:
        return [] if self._req is None else self._req.reactions

    @property
    def last_reaction(self) -> dict | None:
        return self.reactions[-1] if self.reactions else None

    @property
    def utterances(self) -> list[dict]:
        return [] if self._req is None else self._req.utterances

    @property
    def rounds(self) -> int:
        """Previews shown so far in this request."""
        return 0 if self._req is None else len(self._req.shows)

    @property
    def ended(self) -> bool:
        """The request's end is planned: the person confirmed (or is about to) or gave up."""
        return self._req is not None and self._req.end is not None

    @property
    def end(self) -> float | None:
        return None if self._req is None else self._req.end

    @property
    def planned_until(self) -> float:
        """Behaviour is planned up to here (the request's end, or when the person would repeat)."""
        return self._need_request().phases[-1].end

    @property
    def ending_starts(self) -> float | None:
        """When the person starts saying "yes" or "never mind" (None before that is planned)."""
        req = self._need_request()
        last = req.phases[-1]
        return req.words[last.word0].start if last.kind in ENDING else None

    def extend(self) -> bool:
        """Plan the next phase (a repeat, or giving up) as if no preview comes; False once the end is planned."""
        req = self._need_request()
        if req.end is not None:
            return False
        t = req.phases[-1].end
        self._plan("give_up" if t >= self.config.reaction.give_up_after else "repeat", t)
        return True

    def next_time(self) -> float | None:
        """The t of the row ``next_row`` would return now (None: the request is over).
        A simulator's convenience, not part of the protocol."""
        req = self._need_request()
        if not req.rows:
            self._fill_rows()
        return req.rows[0][1]["t"] if req.rows else None

    def timeline(self) -> RequestTimeline:
        """The behaviour of the current request so far (final once it ended)."""
        req = self._need_request()
        end = req.end if req.end is not None else req.phases[-1].end
        spans = [s for u in req.utterances for s in u["spans"]]
        rec = req.recogniser
        hyp_t = np.array(rec.times, dtype=float)
        keep = hyp_t <= end
        wt, wid = [0.0], [""]
        for sh in req.shows:
            if sh["start"] == wt[-1]:
                wid[-1] = sh["object_id"]
            else:
                wt.append(sh["start"])
                wid.append(sh["object_id"])
        return RequestTimeline(
            participant_id=self.participant_id, request_id=req.request_id, target_id=req.target_id,
            duration=end, words=list(req.words), phrases=spans, hyp_times=hyp_t[keep],
            hyp_texts=[x for x, k in zip(rec.texts, keep) if k], wizard_times=np.array(wt), wizard_ids=wid,
            rounds=self._rounds(req), head=list(req.head), head_flags=head_flag_intervals(req.head),
            pointing={s: list(v) for s, v in req.pointing.items()},
            pointing_flags={s: pointing_flag_intervals(v) for s, v in req.pointing.items()},
            losses={k: v[v[:, 0] < end] for k, v in req.losses.items()},
            head_position=np.asarray(self.person.head_position), drift=req.drift, rest=req.rest,
            patterns=list(req.patterns), recognised=list(rec.word_update), outcome=req.outcome or "",
            reactions=[dict(r) for r in req.reactions], utterances=list(req.utterances),
        )

    def truth(self) -> dict:
        return self.timeline().truth()

    # ------------------------------------------------------------------ internals
    def _need_request(self) -> _Request:
        if self._req is None:
            raise RuntimeError(f"{self.participant_id}: call start(request_id, target_id) first")
        return self._req

    def _phase_rngs(self, p: int) -> PhaseStreams:
        return PhaseStreams(child_seed(self._req.seed, FIRST_PHASE_STREAM + p))

    def _rounds(self, req: _Request) -> list[dict]:
        rounds = []
        for k, sh in enumerate(req.shows):
            lo = req.shows[k - 1]["start"] if k else -1.0
            us = [u for u in req.utterances if u["kind"] in SPOKEN and lo <= u["start"] < sh["start"]]
            rounds.append({
                "round": k, "start": us[0]["start"] if us else None, "end": us[-1]["end"] if us else None,
                "guess_time": sh["start"], "guess_id": sh["object_id"], "correct": sh["object_id"] == req.target_id,
                "point": any(u["point"] for u in us),
                "deictic_word": next((u["deictic_word"] for u in us if u["deictic_word"] >= 0), -1),
                "attribute_words": [a for u in us for a in u["attribute_words"]],
                "words": [us[0]["words"][0], us[-1]["words"][1]] if us else [len(req.words)] * 2,
            })
        return rounds

    def _plan(self, kind: str, start: float, shown: int | None = None) -> None:
        """Plan one phase from ``start``: its words (heard by the recogniser), the
        look at a shown block, intended events, distractors, pointing, flags."""
        req, cfg, person, scene = self._req, self.config, self.person, self.scene
        sc, rc, hc, nc = cfg.speech, cfg.reaction, cfg.head, cfg.hands
        p = len(req.phases)
        rng = self._phase_rngs(p)
        target = req.target
        round_index = len(req.shows)
        prev_head_end = req.head[-1].end if req.head else 0.0
        free_at = req.words[-1].end + sc.word_gap[1] if req.words else 0.0
        look = None
        if shown is not None:  # the person turns to the previewed block and acknowledges it
            right = shown == target
            look_at = rnd(start + lognormal(rng["head"], rc.look_median, rc.look_sigma))
            ongoing = req.head[-1] if req.head else None
            if ongoing is not None and ongoing.end > look_at - hc.gap_min:
                ongoing.end = rnd(max(ongoing.onset + 0.05, look_at - rng["head"].uniform(*hc.refixation_gap)))
                look_at = max(look_at, rnd(ongoing.end + hc.refixation_gap[0]))
                prev_head_end = ongoing.end
            for side in ("left", "right"):  # a pointing hand drops as the person turns to the preview
                if req.pointing[side] and req.pointing[side][-1].end > look_at:
                    e = req.pointing[side][-1]
                    e.end = rnd(max(e.onset + 0.05, look_at))
            delay = lognormal(rng["speech"], *((rc.confirm_median, rc.confirm_sigma) if right
                                              else (rc.reject_median, rc.reject_sigma)))
            speech_at = rnd(max(start + delay, look_at + rc.speech_after_look, free_at))
            if rc.p_late_answer > 0 and rng["speech"].random() < rc.p_late_answer:  # hesitates until it is over
                speech_at = rnd(max(speech_at, req.shows[-1]["end"] + rng["speech"].uniform(*rc.late_answer_after)))
            if not right and speech_at >= rc.give_up_after:
                kind = "give_up"
            role = "preview" if right else "rejected"
            look = Event("head", look_at, look_at, "object", scene.ids[shown], scene.aim(shown), False, role)
        elif kind == "request":
            speech_at = rnd(req.onset)
        else:
            speech_at = rnd(max(start, free_at))
        # the words
        hearing = sc
        about, deictic, point = set(), None, False
        if kind == "confirmation":
            phrases = sp.confirmation(rng["speech"])
        elif kind == "give_up":
            phrases = ([sp.rejection(rng["speech"])] if shown is not None else []) + [sp.give_up(rng["speech"])]
        else:
            plan = sp.describe(rng["speech"], person, scene.rows[target], kind != "request", sc,
                               reject=kind == "clarification", scene_rows=scene.rows, target_index=target,
                               previous=req.prev)
            phrases, about, deictic, point = plan["phrases"], plan["about"], plan["deictic"], plan["point"]
        if kind in ENDING and rc.exact_endings:  # recognised correctly: it ends the request
            hearing = replace(sc, p_delete=0.0, p_substitute=0.0)
        words, spans = sp.time_words(rng["speech"], phrases, speech_at, person, sc, round_index, about)
        n0 = len(req.words)
        phase = _Phase(p, kind, start, start, n0, req.recogniser.copy(), hearing)
        self._hear(req, rng["recogniser"], hearing, words)
        for _ in range(rc.max_repeats if kind == "confirmation" and not rc.exact_endings else 0):
            if _acknowledged(req.recogniser, words, n0):
                break
            # nothing of the "yes" came through: the robot does not react, so they say it again
            again, more = sp.time_words(rng["speech"], [["yes"]], rnd(spans[-1][1] + rng["speech"].uniform(
                *rc.repeat_unheard)), person, sc, round_index)
            for w in again:
                w.phrase = len(phrases)
            phrases = phrases + [["yes"]]
            self._hear(req, rng["recogniser"], hearing, again)
            words, spans = words + again, spans + more
        req.words += words
        offsets = np.cumsum([0] + [len(ph) for ph in phrases])
        utt = {"kind": kind, "phase": p, "round": round_index, "start": words[0].start, "end": spans[-1][1],
               "words": [n0, len(req.words)], "text": " ".join(w.text for w in words), "point": bool(point),
               "deictic_word": n0 + int(offsets[deictic[0]]) + deictic[1] if deictic is not None else -1,
               "attribute_words": [n0 + int(offsets[ph]) + i for ph, i in sorted(about)], "spans": spans}
        utt["last_heard"] = _last_heard(req.recogniser, utt)
        req.utterances.append(utt)
        # when the phase ends
        if kind in ENDING:
            heard = [t for t in req.recogniser.word_update[n0:] if not math.isnan(t)]
            first_heard = heard[0] if heard else spans[-1][1]
            if kind == "confirmation" and not rc.exact_endings:  # the last "yes", when it came through
                first_heard = _acknowledged(req.recogniser, words, n0) or first_heard
            end = rnd(max(first_heard, spans[-1][1]) + rng["speech"].uniform(*rc.end_delay))
            req.end, req.outcome = end, "confirmed" if kind == "confirmation" else "gave_up"
        else:
            end = rnd(spans[-1][1] + rc.repeat_after)
        phase.end = end
        req.phases.append(phase)
        if look is not None:  # it lasts as long as it takes to acknowledge: until "yes" or "no" is said
            look.end = rnd(max(look.onset + hc.fixation_min, words[0].end + rng["head"].uniform(*rc.look_hold)))
            look.end = rnd(min(look.end, end - 0.05)) if kind in ENDING else look.end
        if shown is not None:
            req.reactions.append({"object_id": scene.ids[shown], "start": start, "end": req.shows[-1]["end"],
                                  "right": shown == target, "look_onset": look.onset if look is not None else None,
                                  "said": " ".join(words[i].text for i in range(len(phrases[0]))),
                                  "said_at": words[0].start,
                                  "then": {"confirmation": "confirmed", "give_up": "gave_up"}.get(kind, "clarified")})
        # intended events, time-locked to this phase's words
        tid, txyz = scene.ids[target], scene.aim(target)
        new_head = [look] if look is not None else []
        new_point = {"left": [], "right": []}
        if kind in SPOKEN:
            if look is not None:  # a target fixation may cut the look short once it has lasted fixation_min
                floor = look.onset + hc.fixation_min + hc.refixation_gap[1]
            elif kind == "request":
                floor = cfg.patterns.min_onset
            else:  # a phase plans nothing before its start: a preview before it leaves no trace of it
                floor = max(start, prev_head_end + hc.gap_min)
            point_floor = {s: max(start if kind != "request" else cfg.patterns.min_onset,
                                  (req.pointing[s][-1].end + 2 * nc.raise_time) if req.pointing[s] else 0.0)
                           for s in ("left", "right")}
            instances, planned_head, planned_point = plan_intended(rng["intent"], person, req.words, utt,
                                                                   kind == "request", floor, point_floor, cfg)
            req.patterns += instances
            new_head += lay_out(rng["intent"], planned_head, end, hc.gap_min, hc.fixation_min, hc.refixation_gap,
                                "head", tid, txyz, before=look)
            for s in ("left", "right"):
                new_point[s] = lay_out(rng["intent"], planned_point[s], end, 2 * nc.raise_time, nc.pointing_min,
                                       nc.repointing_gap, s, tid, txyz)
        # distractors in the time left
        guess_windows = []
        for k, sh in enumerate(req.shows):
            if sh["object_id"] != tid:
                stop = req.shows[k + 1]["start"] if k + 1 < len(req.shows) else sh["end"]
                seen = look.end if (look is not None and k == len(req.shows) - 1) else sh["start"]
                guess_windows.append((seen, min(stop, sh["end"]), scene.index[sh["object_id"]]))
        # after a preview appears the person looks at it first; otherwise they go on from their last fixation
        fill_from = look.onset if look is not None else (max(start, prev_head_end) if req.head else 0.0)
        distract = fill_head(rng["head"], person, scene, target, req.prev, new_head, fill_from, end, guess_windows,
                             cfg)
        new_head = sorted(new_head + distract, key=lambda e: e.onset)
        flag_head(rng["head"], new_head, prev_head_end, cfg)
        offset_aims(rng["head"], new_head, cfg)
        req.head += new_head
        extra = accidental_pointing(rng["hands"], person, scene, target, spans, start, end,
                                    {s: req.pointing[s] + new_point[s] for s in new_point}, cfg)
        for s in ("left", "right"):
            new = sorted(new_point[s] + extra[s], key=lambda e: e.onset)
            flag_pointing(rng["hands"], new, cfg)
            req.pointing[s] += new

    def _hear(self, req: _Request, rng, hearing, words) -> None:
        req.recogniser.rng, req.recogniser.cfg = rng, hearing
        req.recogniser.hear(words)
        req.recogniser.cfg = self.config.speech

    def _cut(self, start: float) -> None:
        """Forget everything planned from ``start`` on (a preview starts then)."""
        req = self._req
        c = max(i for i, ph in enumerate(req.phases) if ph.start <= start)
        phase = req.phases[c]
        req.phases = req.phases[:c + 1]
        phase.end = start
        n_keep = phase.word0 + sum(1 for w in req.words[phase.word0:] if w.start < start)
        req.words = req.words[:n_keep]
        req.recogniser = phase.recogniser.copy()
        self._hear(req, self._phase_rngs(c)["recogniser"], phase.hearing, req.words[phase.word0:])
        utterances = []
        for u in req.utterances:
            if u["phase"] > c or u["words"][0] >= n_keep:
                continue
            if u["words"][1] > n_keep:  # interrupted: keep what was said
                u = dict(u, words=[u["words"][0], n_keep], point=u["point"] and 0 <= u["deictic_word"] < n_keep,
                         deictic_word=u["deictic_word"] if u["deictic_word"] < n_keep else -1,
                         attribute_words=[a for a in u["attribute_words"] if a < n_keep])
                kept = req.words[u["words"][0]:n_keep]
                u["spans"] = [(min(w.start for w in kept if w.phrase == ph), max(w.end for w in kept if w.phrase == ph))
                              for ph in sorted({w.phrase for w in kept})]
                u["end"] = u["spans"][-1][1]
                u["text"] = " ".join(w.text for w in kept)
                u["last_heard"] = _last_heard(req.recogniser, u)
            utterances.append(u)
        req.utterances = utterances
        req.patterns = [i for i in req.patterns if i["word"] < n_keep]
        alive = {id(i) for i in req.patterns}
        req.head = [e for e in req.head if e.onset < start]
        for s in ("left", "right"):
            req.pointing[s] = [e for e in req.pointing[s] if e.onset < start]
        for e in req.head + req.pointing["left"] + req.pointing["right"]:
            e.links = [i for i in e.links if id(i) in alive]
        for r in req.reactions:  # a reaction not yet spoken is interrupted
            if r["said_at"] is not None and r["said_at"] >= start:
                r.update(said="", said_at=None, then="interrupted")
        req.end = req.outcome = None
        req.rows.clear()
        req.rows_until = req.last_raw_t

    def _fill_rows(self) -> None:
        """Sample the next chunk of rows: those up to the start of the latest
        planned phase (the behaviour before it is known and what follows it is
        planned), or to the request's end."""
        req = self._req
        cfg = self.config
        while not req.rows:
            final = req.end is not None
            hi = req.end if final else req.phases[-1].start
            if not final and hi <= req.rows_until:
                self.extend()
                continue
            tl = self.timeline()
            t = live_times(tl, cfg.sampling, cfg.output, req.rows_until, hi, final)
            req.rows_until = hi
            if len(t):
                cols = datapoint_columns(t, tl, self.person, cfg, req.noise)
                for i in range(len(t)):
                    req.rows.append((t[i], {name: row_value(cols[name][i], name, kind, cfg.output)
                                            for name, kind, _ in DATAPOINT_COLUMNS}))
            elif final:
                return


def _acknowledged(rec: sp.Recogniser, words, n0: int) -> float:
    """When the last attempt at a confirmation (its words from index ``n0``) was
    recognised as said or as its sound-alike, which a listener would take as a yes
    (0.0: nothing of it was)."""
    for i in range(len(words) - 1, -1, -1):
        t = rec.word_update[n0 + i]
        said = words[i].text
        if not math.isnan(t) and rec.first_shown[n0 + i] in (said, sp.CONFUSIONS.get(said)):
            return t
    return 0.0


def _last_heard(rec: sp.Recogniser, utt: dict) -> float:
    """When the last word of the utterance shows in the hypothesis (its end if none does)."""
    heard = [t for t in rec.word_update[utt["words"][0]:utt["words"][1]] if not math.isnan(t)]
    return max(heard + [utt["end"]])

