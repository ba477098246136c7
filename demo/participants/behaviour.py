"""The building blocks of a request's behaviour: words, intended events
time-locked to speech, distractor fixations, pointing, tracker flags and
tracking losses, and the timeline that holds them.

A reactive person (:mod:`demo.participants.reactive`) builds a request phase
by phase from these blocks (the request, a repeat, the reaction to a preview),
so the same functions serve a recording and a live loop.  t = 0 is the moment
the target is shown.  Intended events are time-locked to speech events by the
person's pattern lags (dT = T_speech - T_onset); distractor events fill the
remaining time and are not.  :func:`demo.participants.null_check.untie` is the null
check of a finished recording.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from demo.participants.person import Person, distort
from demo.participants.simulation_config import SimulationConfig
from fusion.data.head_pose import ray_direction

# roles of non-intended head events that a preview causes: the look at a right
# preview ("preview", on the target) and at a wrong one ("rejected")
LOOK_ROLES = ("preview", "rejected")


@dataclass
class Event:
    """A head fixation or a pointing interval (truth)."""

    modality: str  # "head", "left" or "right"
    onset: float
    end: float
    kind: str  # "object", "robot" or "point" (a table point that is no object)
    object_id: str
    aim: tuple[float, float, float]  # intended point (before the person's distortion)
    intended: bool
    role: str  # "intended", a look at a preview (LOOK_ROLES) or the distractor's reason: twin, same_colour,
    # robot, previous, guess, other, accidental
    links: list = field(default_factory=list)  # pattern instances this event serves: dicts
    flag_onset: float | None = None  # when the tracker flags it (None: missed)
    false_flags: list = field(default_factory=list)  # spurious head flags in the movement before it


@dataclass
class RequestTimeline:
    participant_id: str
    request_id: int
    target_id: str
    duration: float
    words: list  # utterances.Word
    phrases: list  # (start, end) voice activity
    hyp_times: np.ndarray
    hyp_texts: list
    wizard_times: np.ndarray  # changes of the displayed guess
    wizard_ids: list  # '' = none
    rounds: list  # dicts, one per preview
    head: list  # Events sorted by onset (non-overlapping)
    head_flags: np.ndarray  # (n, 2) observed head_fixation intervals
    pointing: dict  # side -> list of Events sorted by onset
    pointing_flags: dict  # side -> (n, 2)
    losses: dict  # "head"/"left"/"right" -> (n, 2) tracking-loss intervals
    head_position: np.ndarray  # (3,) mean head centre in this request
    drift: dict  # name -> (amplitudes, periods, phases) arrays
    rest: dict  # side -> (tip (3,), direction (3,))
    patterns: list  # pattern instances (dicts)
    recognised: list = field(default_factory=list)  # per word: first shown in the hypothesis (nan: deleted)
    outcome: str = ""  # "confirmed" or "gave_up" once the request is over
    reactions: list = field(default_factory=list)  # one per preview
    utterances: list = field(default_factory=list)

    def truth(self) -> dict:
        finalise_patterns(self)
        index = {id(inst): k for k, inst in enumerate(self.patterns)}

        def ev(e: Event):
            return {"modality": e.modality, "onset": e.onset, "end": e.end, "kind": e.kind,
                    "object_id": e.object_id, "aim": [round(v, 4) for v in e.aim], "intended": e.intended,
                    "role": e.role, "patterns": [index[id(x)] for x in e.links]}

        events = [ev(e) for e in self.head] + [ev(e) for s in ("left", "right") for e in self.pointing[s]]
        return {
            "request_id": self.request_id,
            "target_id": self.target_id,
            "duration": self.duration,
            "outcome": self.outcome,
            "speech_onset": self.words[0].start if self.words else None,
            "rounds": self.rounds,
            "reactions": self.reactions,
            "utterances": [{k: v for k, v in u.items() if k != "spans"} for u in self.utterances],
            "words": [[w.text, w.start, w.end, w.kind] for w in self.words],
            "patterns": self.patterns,
            "events": events,
        }


def lognormal(rng, median, sigma, size=None):
    return median * np.exp(rng.normal(0.0, sigma, size))


def rnd(x: float) -> float:
    """Behaviour times are kept to the millisecond."""
    return round(float(x), 3)


class Scene:
    """Object look-ups for one participant's scene."""

    def __init__(self, objects: list[dict]):
        self.rows = objects
        self.ids = [o["object_id"] for o in objects]
        self.index = {o["object_id"]: i for i, o in enumerate(objects)}
        self.xyz = np.array([[o["x"], o["y"], o["z"]] for o in objects], dtype=float)
        self.kind = [(o["colour"], o["shape"], o["size"]) for o in objects]

    def twins(self, i):
        return [j for j in range(len(self.rows)) if j != i and self.kind[j] == self.kind[i]]

    def same_colour(self, i):
        return [j for j in range(len(self.rows))
                if j != i and self.kind[j][0] == self.kind[i][0] and self.kind[j] != self.kind[i]]

    def others(self, i):
        return [j for j in range(len(self.rows)) if j != i]

    def aim(self, i) -> tuple[float, float, float]:
        return tuple(float(v) for v in self.xyz[i])


def pick(rng, options):
    return options[int(rng.integers(len(options)))]


def choose_weighted(rng, weights: dict):
    names = [k for k, w in weights.items() if w > 0]
    cum = np.cumsum([weights[k] for k in names])
    return names[min(int(np.searchsorted(cum, rng.random() * cum[-1], side="right")), len(names) - 1)]


def fixation_duration(rng, cfg, person: Person) -> float:
    hc = cfg.head
    return max(hc.fixation_min, float(person.fixation_scale * lognormal(rng, hc.fixation_median, hc.fixation_sigma)))


def pointing_duration(rng, cfg) -> float:
    c = cfg.hands
    return max(c.pointing_min, float(lognormal(rng, c.pointing_median, c.pointing_sigma)))


def plan_intended(rng, person: Person, words: list, utterance: dict, first: bool, floor: float,
                  point_floor: dict, cfg: SimulationConfig):
    """The pattern instances of one utterance and their planned intended events
    ((onset, duration, instance) per modality), time-locked to its words.  No
    onset is earlier than ``floor`` (head) or ``point_floor[side]``; an instance
    moved there is marked ``clipped``."""
    pc = cfg.patterns
    instances, head, pointing = [], [], {"left": [], "right": []}
    r = utterance["round"]

    def head_event(speech_time, lag_key, inst):
        lag = person.lags[lag_key] + float(rng.normal(0.0, pc.jitter_sd))
        onset = speech_time - lag
        if onset < floor:
            onset, inst["clipped"] = floor, True
        inst["head_lag_planned"] = round(lag, 4)
        head.append((onset, fixation_duration(rng, cfg, person), inst))

    n0 = utterance["words"][0]
    w0 = words[n0]
    # P1: fixation before the onset of the request's speech
    if rng.random() < (pc.p_p1 if first else pc.p_p1_clarification):
        inst = {"pattern": "P1", "speech_event": "onset", "word": n0, "speech_time": w0.start,
                "round": r, "head_event": -1, "point_event": -1, "hand": ""}
        head_event(w0.start, "P1_head", inst)
        instances.append(inst)
    if utterance["deictic_word"] >= 0:
        dw = words[utterance["deictic_word"]]
        inst = {"pattern": "P2", "speech_event": "deictic", "word": utterance["deictic_word"],
                "speech_time": dw.start, "round": r, "head_event": -1, "point_event": -1, "hand": ""}
        if rng.random() < pc.p_p2_head:
            head_event(dw.start, "P2_head", inst)
        if utterance["point"]:
            other = "left" if person.dominant == "right" else "right"
            side = person.dominant if rng.random() < person.p_dominant else other
            lag = person.lags["P2_point"] + float(rng.normal(0.0, pc.jitter_sd))
            onset = dw.start - lag
            if onset < point_floor[side]:
                onset, inst["point_clipped"] = point_floor[side], True
            inst["hand"] = side
            inst["point_lag_planned"] = round(lag, 4)
            pointing[side].append((onset, pointing_duration(rng, cfg), inst))
        instances.append(inst)
    for a in utterance["attribute_words"]:
        if rng.random() < pc.p_p3:
            aw = words[a]
            inst = {"pattern": "P3", "speech_event": "attribute", "word": a, "speech_time": aw.start,
                    "round": r, "head_event": -1, "point_event": -1, "hand": ""}
            head_event(aw.start, "P3_head", inst)
            instances.append(inst)
    return instances, head, pointing


def lay_out(rng, planned, end, gap, min_dur, refix_gap, modality, tid, xyz, before: Event | None = None):
    """Intended intervals from planned (onset, duration, instance) triples.

    A planned onset inside (or within ``gap`` after) the previous interval
    re-fixates: the previous one ends a short movement (``refix_gap``, uniform)
    before it, so each instance's realised onset is its planned one.  Only when
    that would leave the previous intended interval shorter than ``min_dur``
    (two onsets a fraction of a second apart) does one interval serve both.
    ``before`` is an interval already placed (the look at a preview) that the
    first one may cut short; intervals end by ``end`` - 0.05."""
    planned = sorted(planned, key=lambda x: x[0])
    events: list[Event] = [before] if before is not None else []
    for onset, d, inst in planned:
        onset = rnd(onset)
        e_end = rnd(min(onset + d, end - 0.05))
        if e_end - onset < min_dur:
            continue  # no room before the phase ends
        if events and onset < events[-1].end + gap:
            prev = events[-1]
            cut = rnd(onset - rng.uniform(*refix_gap))
            if cut - prev.onset < min_dur:
                if prev.intended:
                    prev.links.append(inst)  # too close to re-fixate: one interval serves both
                continue
            prev.end = cut
        events.append(Event(modality, onset, e_end, "object", tid, xyz, True, "intended", [inst]))
    return events[1:] if before is not None else events


def fill_head(rng, person, scene: Scene, target, prev_target, fixed: list[Event], start: float, stop: float,
              guess_windows, cfg) -> list[Event]:
    """Distractor fixations in the time of [start, stop] that the ``fixed`` events
    (intended ones, looks at previews; sorted) leave free.  ``guess_windows``:
    (from, to, object index) while a rejected guess's preview is still shown."""
    hc = cfg.head
    weights = dict(hc.distractor_weights)
    pools = {"twin": scene.twins(target), "same_colour": scene.same_colour(target),
             "other": [j for j in scene.others(target) if j != prev_target]}
    if prev_target is not None and prev_target != target:
        pools["previous"] = [prev_target]
    events = []
    slots, a = [], start
    for e in fixed:
        slots.append((a, e.onset))
        a = max(a, e.end)
    slots.append((a, stop))
    for a, b in slots:
        t = a + (0.0 if a == 0.0 else float(max(hc.gap_min, lognormal(rng, hc.gap_median, hc.gap_sigma))))
        while True:
            d = fixation_duration(rng, cfg, person)
            if t + d + hc.gap_min > b:
                break
            shown = next((g for s, e, g in guess_windows if s <= t < e), None)
            w = {k: v for k, v in weights.items()
                 if pools.get(k) or k == "robot" or (k == "guess" and shown is not None)}
            role = choose_weighted(rng, w)
            if role == "robot":
                kind, oid, aim = "robot", "", tuple(hc.robot_point)
            else:
                j = shown if role == "guess" else pick(rng, pools[role])
                kind, oid, aim = "object", scene.ids[j], scene.aim(j)
            events.append(Event("head", rnd(t), rnd(t + d), kind, oid, aim, False, role))
            t += d + float(max(hc.gap_min, lognormal(rng, hc.gap_median, hc.gap_sigma)))
    return events


def flag_head(rng, events: list[Event], prev_end: float, cfg) -> None:
    """The tracker's view of these (sorted) fixations: each flagged a detection
    delay late or missed, a few spurious flags during the movement before it."""
    hc = cfg.head
    for e in events:
        gap = e.onset - prev_end
        e.false_flags = []
        for _ in range(rng.poisson(hc.false_fixation_rate * max(gap, 0.0))):
            d = rng.uniform(*hc.false_fixation_duration)
            if gap > d + 0.1:
                s = prev_end + rng.uniform(0.05, gap - d - 0.05)
                e.false_flags.append((rnd(s), rnd(s + d)))
        e.flag_onset = rnd(e.onset + rng.uniform(*hc.detect_delay)) if rng.random() >= hc.p_missed_fixation else None
        prev_end = e.end


def offset_aims(rng, events: list[Event], cfg) -> None:
    """A small per-fixation offset of where the aim lands (not for the robot glance)."""
    offsets = rng.normal(0.0, cfg.head.aim_offset_sd, (len(events), 2))
    for e, o in zip(events, offsets):
        if e.kind != "robot":
            e.aim = (round(e.aim[0] + o[0], 4), round(e.aim[1] + o[1], 4), e.aim[2])


def flagged_onset(e: Event) -> float | None:
    """When the tracker's flag of ``e`` rises (None: missed, or the event was cut before it)."""
    return e.flag_onset if e.flag_onset is not None and e.flag_onset < e.end else None


def head_flag_intervals(events: list[Event]) -> np.ndarray:
    flags = [f for e in events for f in e.false_flags if f[1] <= e.onset]
    flags += [(flagged_onset(e), e.end) for e in events if flagged_onset(e) is not None]
    return np.array(sorted(flags), dtype=float).reshape(-1, 2)


def accidental_pointing(rng, person, scene: Scene, target, spans, start: float, stop: float,
                        existing: dict, cfg) -> dict:
    """Gesturing while talking that the tracker classifies as pointing, at
    non-target places, in [start, stop]: per side, events that keep clear of
    ``existing[side]``."""
    hc = cfg.hands
    spans = np.array([s for s in spans if s[1] > s[0]], dtype=float).reshape(-1, 2)
    talk = float(np.sum(spans[:, 1] - spans[:, 0]))
    out = {}
    for side in ("left", "right"):
        share = hc.accidental_dominant_share if side == person.dominant else 1.0 - hc.accidental_dominant_share
        n_talk = rng.poisson(share * hc.accidental_rate_speaking * talk) if talk > 0 else 0
        n_idle = rng.poisson(share * hc.accidental_rate_idle * max(stop - start, 0.0))
        onsets = []
        for _ in range(n_talk):
            k = int(rng.choice(len(spans), p=(spans[:, 1] - spans[:, 0]) / talk))
            onsets.append(rng.uniform(spans[k, 0], spans[k, 1]))
        onsets += list(rng.uniform(start, max(start, stop), n_idle))
        events = list(existing[side])
        new = []
        for onset in sorted(onsets):
            d = pointing_duration(rng, cfg)
            onset, end = rnd(onset), rnd(min(onset + d, stop - 0.05))
            if end - onset < hc.pointing_min:
                continue
            margin = 2 * hc.raise_time
            if any(onset < e.end + margin and e.onset < end + margin for e in events):
                continue
            if rng.random() < hc.p_accidental_on_object:
                j = pick(rng, scene.others(target))
                kind, oid, aim = "object", scene.ids[j], scene.aim(j)
            else:
                while True:  # a table point away from the target
                    x0, x1, y0, y1 = hc.accidental_region
                    xy = rng.uniform((x0, y0), (x1, y1))
                    if np.hypot(*(xy - scene.xyz[target, :2])) > hc.accidental_min_distance:
                        break
                kind, oid, aim = "point", "", (float(xy[0]), float(xy[1]), 0.0)
            e = Event(side, onset, end, kind, oid, aim, False, "accidental")
            events.append(e)
            new.append(e)
        out[side] = new
    return out


def flag_pointing(rng, events: list[Event], cfg) -> None:
    """The hand tracker flags pointing without delay but misses some."""
    for e in events:
        e.flag_onset = e.onset if rng.random() >= cfg.hands.p_missed_pointing else None


def pointing_flag_intervals(events: list[Event]) -> np.ndarray:
    return np.array([(e.onset, e.end) for e in events if flagged_onset(e) is not None],
                    dtype=float).reshape(-1, 2)


def loss_intervals(rng, end: float, rate: float, median: float, sigma: float) -> np.ndarray:
    """Tracking-loss episodes: a Poisson process of log-normal lengths, merged."""
    n = rng.poisson(rate * end)
    starts = np.sort(rng.uniform(0.0, end, n))
    durs = lognormal(rng, median, sigma, n)
    out = []
    for s, d in zip(starts, durs):
        s, e = rnd(s), rnd(min(s + d, end))
        if out and s <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], e))
        elif e > s:
            out.append((s, e))
    return np.array(out, dtype=float).reshape(-1, 2)


def drift_params(rng, n_terms: int, amplitude: float, periods) -> tuple:
    amps = rng.normal(0.0, amplitude / np.sqrt(n_terms), n_terms)
    per = rng.uniform(*periods, n_terms)
    ph = rng.uniform(0.0, 2 * np.pi, n_terms)
    return amps, per, ph


def head_drift(rng, cfg) -> dict:
    hc = cfg.head
    return {
        "yaw": drift_params(rng, 3, hc.drift_amplitude, hc.drift_period),
        "pitch": drift_params(rng, 3, hc.drift_amplitude, hc.drift_period),
        "roll": drift_params(rng, 2, hc.roll_sd, hc.drift_period),
        "sway_x": drift_params(rng, 2, hc.sway_amplitude, hc.drift_period),
        "sway_y": drift_params(rng, 2, hc.sway_amplitude, hc.drift_period),
        "sway_z": drift_params(rng, 2, hc.sway_amplitude * 0.5, hc.drift_period),
    }


def rest_pose(rng, side: str, cfg) -> tuple[np.ndarray, np.ndarray]:
    hc = cfg.hands
    sign = 1.0 if side == "left" else -1.0
    tip = np.array(hc.rest_tip) * (1.0, sign, 1.0) + rng.normal(0.0, hc.rest_jitter, 3)
    yaw, pitch = rng.normal(0.0, hc.rest_direction_sd), 0.5 + rng.normal(0.0, hc.rest_direction_sd)
    direction = ray_direction(pitch, yaw)
    return tip, direction


def finalise_patterns(tl: RequestTimeline) -> None:
    """Point each pattern instance at the events that serve it and record its
    realised and flagged lags (idempotent; run whenever the events changed)."""
    for inst in tl.patterns:
        inst["head_event"] = inst["point_event"] = -1
        inst["head_owner"] = inst["point_owner"] = False
    for i, e in enumerate(tl.head):
        for k, inst in enumerate(e.links):
            inst["head_event"] = i
            inst["head_owner"] = k == 0  # its planned onset made the fixation; later ones were merged in
    offset = len(tl.head)
    point_of = {}
    for s in ("left", "right"):
        for i, e in enumerate(tl.pointing[s]):
            for k, inst in enumerate(e.links):
                inst["point_event"] = offset + i
                inst["point_owner"] = k == 0
                point_of[id(inst)] = e
        offset += len(tl.pointing[s])

    def lag(inst, t):
        return None if t is None else round(inst["speech_time"] - t, 4)

    for inst in tl.patterns:
        # when the anchor word first shows in the recogniser's hypothesis (what a
        # recording can time words by); None for the onset (voice activity) or a deleted word
        rec = tl.recognised[inst["word"]] if inst["speech_event"] != "onset" else float("nan")
        inst["speech_recognised"] = None if math.isnan(rec) else round(float(rec), 4)
        k = inst["head_event"]
        inst["head_lag"] = lag(inst, tl.head[k].onset) if k >= 0 else None
        # what a tracker shows: the onset of the flag (late by the detection delay; None if missed)
        inst["head_onset_flagged"] = flagged_onset(tl.head[k]) if k >= 0 else None
        inst["head_lag_flagged"] = lag(inst, inst["head_onset_flagged"])
        e = point_of.get(id(inst))
        inst["point_lag"] = lag(inst, e.onset) if e is not None else None
        inst["point_onset_flagged"] = flagged_onset(e) if e is not None else None
        inst["point_lag_flagged"] = lag(inst, inst["point_onset_flagged"])


def head_aim_points(person: Person, events: list[Event]) -> np.ndarray:
    """(n, 3) points the head actually aims at: table points distorted by the
    person's bias and gain; the robot glance undistorted."""
    out = np.array([e.aim for e in events], dtype=float).reshape(-1, 3)
    table = np.array([e.kind != "robot" for e in events], dtype=bool)
    if table.any():
        out[table, :2] = distort(person.head_bias, person.head_gain, out[table, :2])
    return out
