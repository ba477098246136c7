"""The continuous timeline of one request: speech, wizard, head fixations,
pointing and tracking losses, generated before any sampling so that event and
fixed-rate datasets of the same seed show the same behaviour.

t = 0 is the moment the target is shown.  Intended events are time-locked to
speech events by the person's pattern lags (dT = T_speech - T_onset); distractor
events fill the remaining time and are not.  With ``timing_link=False`` the
intended events keep their count, durations and objects but their onsets are
placed uniformly in the request, independently of speech.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from demo.participants import utterances as sp
from demo.participants.simulation_config import SimulationConfig
from demo.participants.person import Person, distort
from fusion.data.head_pose import ray_direction

STREAMS = ("speech", "wizard", "intent", "nolink", "head", "hands", "tracking")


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
    role: str  # "intended", or the distractor's reason: twin, same_colour, robot, previous, guess, preview, other,
    # accidental
    links: list = field(default_factory=list)  # pattern instances this event serves: dicts


@dataclass
class RequestTimeline:
    participant_id: str
    request_id: int
    target_id: str
    duration: float
    words: list  # speech.Word
    phrases: list  # (start, end) voice activity
    hyp_times: np.ndarray
    hyp_texts: list
    wizard_times: np.ndarray  # changes of the displayed guess
    wizard_ids: list  # '' = none
    rounds: list  # dicts
    head: list  # Events sorted by onset (non-overlapping)
    head_flags: np.ndarray  # (n, 2) observed head_fixation intervals
    pointing: dict  # side -> list of Events sorted by onset
    pointing_flags: dict  # side -> (n, 2)
    losses: dict  # "head"/"left"/"right" -> (n, 2) tracking-loss intervals
    head_position: np.ndarray  # (3,) mean head centre in this request
    drift: dict  # name -> (amplitudes, periods, phases) arrays
    rest: dict  # side -> (tip (3,), direction (3,))
    patterns: list  # pattern instances (dicts)

    def truth(self) -> dict:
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
            "speech_onset": self.words[0].start if self.words else None,
            "rounds": self.rounds,
            "words": [[w.text, w.start, w.end, w.kind] for w in self.words],
            "patterns": self.patterns,
            "events": events,
        }


def _lognormal(rng, median, sigma, size=None):
    return median * np.exp(rng.normal(0.0, sigma, size))


def _r(x: float) -> float:
    return round(float(x), 3)


class _Scene:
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


def _pick(rng, options):
    return options[int(rng.integers(len(options)))]


def _choose_weighted(rng, weights: dict):
    names = [k for k, w in weights.items() if w > 0]
    w = np.array([weights[k] for k in names], dtype=float)
    return names[int(rng.choice(len(names), p=w / w.sum()))]


def _wizard_guess(rng, scene: _Scene, target: int, excluded: set, round_index: int, n_attr: int,
                  pointed: bool, cfg) -> int:
    wc = cfg.wizard
    if round_index + 1 >= wc.max_rounds:
        return target
    p = wc.p_base + wc.p_per_attribute * n_attr + wc.p_pointed * pointed + wc.p_per_round * round_index
    if rng.random() < min(p, wc.p_max):
        return target
    pools = {
        "twin": [j for j in scene.twins(target) if j not in excluded],
        "same_colour": [j for j in scene.same_colour(target) if j not in excluded],
        "other": [j for j in scene.others(target) if j not in excluded],
    }
    weights = {k: w for k, w in wc.wrong_weights if pools.get(k)}
    if not weights:
        return target
    return _pick(rng, pools[_choose_weighted(rng, weights)])


def _speech_and_wizard(streams, person: Person, scene: _Scene, target: int, cfg: SimulationConfig):
    """Rounds of utterance -> wizard guess -> rejection or confirmation."""
    rs, rw = streams["speech"], streams["wizard"]
    sc, wc = cfg.speech, cfg.wizard
    recogniser = sp.Recogniser(rs, sc)
    words, phrases, rounds = [], [], []
    wiz_t, wiz_id = [0.0], [""]
    excluded: set = set()
    start = max(cfg.person.onset_min, float(person.onset_delay * np.exp(rs.normal(0.0, cfg.person.onset_jitter_sigma))))
    r = 0
    while True:
        plan = sp.describe(rs, person, scene.rows[target], r > 0, sc)
        w, spans = sp.time_words(rs, plan["phrases"], start, person, sc, r, plan["about"])
        n0 = len(words)
        recogniser.hear(w)
        words += w
        phrases += spans
        # index of words by (phrase, position) for pattern anchors
        offsets = np.cumsum([0] + [len(p) for p in plan["phrases"]])
        deictic_word = -1
        if plan["deictic"] is not None:
            deictic_word = n0 + int(offsets[plan["deictic"][0]]) + plan["deictic"][1]
        attr_words = [n0 + int(offsets[p]) + i for p, i in sorted(plan["about"])]
        if r > 0 and wc.clear_guess_on_no:  # the operator hears "no" and hides the guess
            wiz_t.append(_r(max(w[0].end + wc.clear_delay, wiz_t[-1])))
            wiz_id.append("")
        last_heard = max([t for t in recogniser.word_update[n0:] if t == t] + [spans[-1][1]])
        guess_t = _r(max(last_heard + _lognormal(rw, wc.deliberation_median, wc.deliberation_sigma),
                         wiz_t[-1] + 0.1))
        guess = _wizard_guess(rw, scene, target, excluded, r, len(attr_words), plan["point"], cfg)
        wiz_t.append(guess_t)
        wiz_id.append(scene.ids[guess])
        rounds.append({"round": r, "start": w[0].start, "end": spans[-1][1], "guess_time": guess_t,
                       "guess_id": scene.ids[guess], "correct": guess == target, "point": plan["point"],
                       "deictic_word": deictic_word, "attribute_words": attr_words,
                       "words": [n0, len(words)]})
        if guess == target:
            confirm_t = guess_t + float(_lognormal(rw, wc.preview_median, wc.preview_sigma))
            w, spans = sp.time_words(rs, sp.confirmation(rs), confirm_t, person, sc, r + 1)
            n1 = len(recogniser.word_update)
            # the confirmation is always recognised correctly (it ends the request)
            recogniser.cfg = _no_delete(sc)
            recogniser.hear(w)
            recogniser.cfg = sc
            words += w
            phrases += spans
            yes_t = recogniser.word_update[n1]
            end = _r(max(yes_t, spans[-1][1]) + rw.uniform(*wc.end_delay))
            break
        excluded.add(guess)
        start = guess_t + float(_lognormal(rw, wc.reject_median, wc.reject_sigma))
        r += 1
    hyp_t = np.array(recogniser.times)
    keep = hyp_t <= end
    return {
        "words": words, "phrases": phrases, "rounds": rounds, "end": end,
        "hyp_times": hyp_t[keep], "hyp_texts": [x for x, k in zip(recogniser.texts, keep) if k],
        "wizard_times": np.array(wiz_t), "wizard_ids": wiz_id,
        "recognised": list(recogniser.word_update),  # per word: first shown in the hypothesis (nan: deleted)
    }


def _no_delete(sc):
    return replace(sc, p_delete=0.0, p_substitute=0.0)


def _duration(rng, cfg, person: Person) -> float:
    hc = cfg.head
    return max(hc.fixation_min, float(person.fixation_scale * _lognormal(rng, hc.fixation_median, hc.fixation_sigma)))


def _pointing_duration(rng, cfg) -> float:
    c = cfg.hands
    return max(c.pointing_min, float(_lognormal(rng, c.pointing_median, c.pointing_sigma)))


def _intended(streams, person, scene, target, sw, cfg):
    """Pattern instances and their intended events, time-locked to speech."""
    ri = streams["intent"]
    pc = cfg.patterns
    words = sw["words"]
    tgt_xyz = tuple(float(v) for v in scene.xyz[target])
    tid = scene.ids[target]
    instances, head, pointing = [], [], {"left": [], "right": []}

    def head_event(speech_time, lag_key, inst):
        lag = person.lags[lag_key] + float(ri.normal(0.0, pc.jitter_sd))
        onset = max(pc.min_onset, speech_time - lag)
        d = _duration(ri, cfg, person)
        inst["head_lag_planned"] = round(lag, 4)
        head.append((onset, d, inst))

    for rd in sw["rounds"]:
        r = rd["round"]
        w0 = words[rd["words"][0]]
        # P1: fixation before the onset of the request's speech
        p1 = pc.p_p1 if r == 0 else pc.p_p1_clarification
        if ri.random() < p1:
            inst = {"pattern": "P1", "speech_event": "onset", "word": rd["words"][0], "speech_time": w0.start,
                    "round": r, "head_event": -1, "point_event": -1, "hand": ""}
            head_event(w0.start, "P1_head", inst)
            instances.append(inst)
        if rd["deictic_word"] >= 0:
            dw = words[rd["deictic_word"]]
            inst = {"pattern": "P2", "speech_event": "deictic", "word": rd["deictic_word"],
                    "speech_time": dw.start, "round": r, "head_event": -1, "point_event": -1, "hand": ""}
            if ri.random() < pc.p_p2_head:
                head_event(dw.start, "P2_head", inst)
            if rd["point"]:
                other = "left" if person.dominant == "right" else "right"
                side = person.dominant if ri.random() < person.p_dominant else other
                lag = person.lags["P2_point"] + float(ri.normal(0.0, pc.jitter_sd))
                onset = max(pc.min_onset, dw.start - lag)
                inst["hand"] = side
                inst["point_lag_planned"] = round(lag, 4)
                pointing[side].append((onset, _pointing_duration(ri, cfg), inst))
            instances.append(inst)
        for a in rd["attribute_words"]:
            if ri.random() < pc.p_p3:
                aw = words[a]
                inst = {"pattern": "P3", "speech_event": "attribute", "word": a, "speech_time": aw.start,
                        "round": r, "head_event": -1, "point_event": -1, "hand": ""}
                head_event(aw.start, "P3_head", inst)
                instances.append(inst)

    end = sw["end"]
    gap = cfg.head.gap_min
    hc, nc = cfg.head, cfg.hands
    # Every planned onset starts its own interval: the person re-fixates (or
    # re-points) when the speech event comes, ending the ongoing one shortly before.
    head_events = _refixate(ri, head, end, gap, hc.fixation_min, hc.refixation_gap, "head", tid, tgt_xyz)
    point_events = {s: _refixate(ri, pointing[s], end, 2 * nc.raise_time, nc.pointing_min, nc.repointing_gap,
                                 s, tid, tgt_xyz)
                    for s in ("left", "right")}
    if not cfg.timing_link:
        rn = streams["nolink"]
        _place_uniform(rn, head_events, end, gap, pc.min_onset)
        for s in ("left", "right"):
            _place_uniform(rn, point_events[s], end, 2 * nc.raise_time, pc.min_onset)
    return instances, head_events, point_events


def _refixate(rng, planned, end, gap, min_dur, refix_gap, modality, tid, xyz):
    """Intended intervals from planned (onset, duration, instance) triples.

    A planned onset inside (or within ``gap`` after) the previous intended
    interval re-fixates: the previous one ends a short movement (``refix_gap``,
    uniform) before it, so each instance's realised onset is its planned one.
    Only when that would leave the previous interval shorter than ``min_dur``
    (two onsets a fraction of a second apart) does one interval serve both."""
    planned = sorted(planned, key=lambda x: x[0])
    events: list[Event] = []
    for onset, d, inst in planned:
        onset = _r(onset)
        e_end = _r(min(onset + d, end - 0.05))
        if e_end - onset < min_dur:
            continue  # no room before the request ends
        if events and onset < events[-1].end + gap:
            prev = events[-1]
            cut = _r(onset - rng.uniform(*refix_gap))
            if cut - prev.onset < min_dur:
                prev.links.append(inst)  # too close to re-fixate: one interval serves both
                continue
            prev.end = cut
        events.append(Event(modality, onset, e_end, "object", tid, xyz, True, "intended", [inst]))
    return events


def _place_uniform(rng, events: list[Event], end: float, gap: float, start: float) -> None:
    """Null check: the same events (durations, objects) at onsets uniform over
    the request, non-overlapping (uniform spacings), in random order."""
    if not events:
        return
    durs = np.array([e.end - e.onset for e in events])
    free = max(0.0, end - 0.05 - start - float(np.sum(durs + gap)))
    cuts = np.sort(rng.uniform(0.0, free, len(events)))
    order = rng.permutation(len(events))
    t = start
    placed = []
    prev_cut = 0.0
    for k, c in zip(order, cuts):
        t += c - prev_cut
        prev_cut = c
        e = events[k]
        e.onset, e.end = _r(t), _r(t + durs[k])
        t += durs[k] + gap
        placed.append(e)
    events[:] = placed


def _fill_head(rng, person, scene, target, prev_target, intended: list[Event], sw, cfg, nolink=None) -> list[Event]:
    """Distractor fixations in the time the intended ones leave free.  ``nolink``
    (the null check's generator) unties the preview's looks at the target from
    the confirmation that follows them."""
    hc = cfg.head
    end = sw["end"]
    weights = dict(hc.distractor_weights)
    guess_windows = []  # (start, stop, object index, role) while a guess is displayed
    wt, wid = sw["wizard_times"], sw["wizard_ids"]
    for k in range(len(wt)):
        if wid[k]:
            stop = wt[k + 1] if k + 1 < len(wt) else end
            role = "guess" if wid[k] != scene.ids[target] else "preview"  # a right guess is the robot's preview
            guess_windows.append((wt[k], stop, scene.index[wid[k]], role))
    pools = {"twin": scene.twins(target), "same_colour": scene.same_colour(target),
             "other": [j for j in scene.others(target) if j != prev_target]}
    if prev_target is not None and prev_target != target:
        pools["previous"] = [prev_target]
    events = []
    bounds = [(e.onset, e.end) for e in intended]
    free_start = 0.0
    slots = []
    for a, b in bounds:
        slots.append((free_start, a))
        free_start = b
    slots.append((free_start, end))
    for a, b in slots:
        t = a + (0.0 if a == 0.0 else float(max(hc.gap_min, _lognormal(rng, hc.gap_median, hc.gap_sigma))))
        while True:
            d = _duration(rng, cfg, person)
            if t + d + hc.gap_min > b:
                break
            shown = next(((g, gr) for s, e, g, gr in guess_windows if s <= t < e), (None, ""))
            w = {k: v for k, v in weights.items()
                 if (k in pools and pools[k]) or (k == "robot") or (k == shown[1])}
            role = _choose_weighted(rng, w)
            if role == "robot":
                kind, oid, aim = "robot", "", tuple(hc.robot_point)
            else:
                j = shown[0] if role in ("guess", "preview") else _pick(rng, pools[role])
                kind, oid, aim = "object", scene.ids[j], tuple(float(v) for v in scene.xyz[j])
            events.append(Event("head", _r(t), _r(t + d), kind, oid, aim, False, role))
            t += d + float(max(hc.gap_min, _lognormal(rng, hc.gap_median, hc.gap_sigma)))
    if nolink is not None and events:
        # Null check: a look at the target during the preview, just before "yes
        # that is it", is a speech-locked look too.  Each one swaps what it looks
        # at with a distractor fixation drawn uniformly from the request; the
        # timings, and how often and how long the target is looked at, stay.
        for i in [k for k, e in enumerate(events) if e.role == "preview"]:
            j = int(nolink.integers(len(events)))
            a, b = events[i], events[j]
            a.kind, a.object_id, a.aim, a.role, b.kind, b.object_id, b.aim, b.role = (
                b.kind, b.object_id, b.aim, b.role, a.kind, a.object_id, a.aim, a.role)
    allev = sorted(intended + events, key=lambda e: e.onset)
    return allev


def _head_flags(rng, events: list[Event], cfg) -> tuple[np.ndarray, list]:
    """The tracker's head_fixation intervals: late by a detection delay, a few
    fixations missed, a few spurious flags during movement.  Also, per event,
    the time its flag rises (None when the tracker misses it)."""
    hc = cfg.head
    flags, flagged = [], []
    prev_end = 0.0
    for e in events:
        gap = e.onset - prev_end
        n_false = rng.poisson(hc.false_fixation_rate * max(gap, 0.0))
        for _ in range(n_false):
            d = rng.uniform(*hc.false_fixation_duration)
            if gap > d + 0.1:
                s = prev_end + rng.uniform(0.05, gap - d - 0.05)
                flags.append((_r(s), _r(s + d)))
        onset_flag = None
        if rng.random() >= hc.p_missed_fixation:
            s = _r(e.onset + rng.uniform(*hc.detect_delay))
            if s < e.end:
                flags.append((s, e.end))
                onset_flag = s
        flagged.append(onset_flag)
        prev_end = e.end
    flags.sort()
    return np.array(flags, dtype=float).reshape(-1, 2), flagged


def _accidental(rng, person, scene, target, sw, intended: dict, cfg) -> dict:
    """Gesturing while talking that the tracker classifies as pointing, at
    non-target places."""
    hc = cfg.hands
    end = sw["end"]
    spans = np.array(sw["phrases"], dtype=float).reshape(-1, 2)
    talk = float(np.sum(spans[:, 1] - spans[:, 0]))
    out = {}
    for side in ("left", "right"):
        share = hc.accidental_dominant_share if side == person.dominant else 1.0 - hc.accidental_dominant_share
        n_talk = rng.poisson(share * hc.accidental_rate_speaking * talk)
        n_idle = rng.poisson(share * hc.accidental_rate_idle * end)
        onsets = []
        for _ in range(n_talk):
            k = int(rng.choice(len(spans), p=(spans[:, 1] - spans[:, 0]) / talk))
            onsets.append(rng.uniform(spans[k, 0], spans[k, 1]))
        onsets += list(rng.uniform(0.0, end, n_idle))
        events = list(intended[side])
        for onset in sorted(onsets):
            d = _pointing_duration(rng, cfg)
            onset, stop = _r(onset), _r(min(onset + d, end - 0.05))
            if stop - onset < hc.pointing_min:
                continue
            margin = 2 * hc.raise_time
            if any(onset < e.end + margin and e.onset < stop + margin for e in events):
                continue
            if rng.random() < hc.p_accidental_on_object:
                j = _pick(rng, scene.others(target))
                kind, oid, aim = "object", scene.ids[j], tuple(float(v) for v in scene.xyz[j])
            else:
                while True:  # a table point away from the target
                    x0, x1, y0, y1 = hc.accidental_region
                    xy = rng.uniform((x0, y0), (x1, y1))
                    if np.hypot(*(xy - scene.xyz[target, :2])) > hc.accidental_min_distance:
                        break
                kind, oid, aim = "point", "", (float(xy[0]), float(xy[1]), 0.0)
            events.append(Event(side, onset, stop, kind, oid, aim, False, "accidental"))
        out[side] = sorted(events, key=lambda e: e.onset)
    return out


def _pointing_flags(rng, events: list[Event], cfg) -> tuple[np.ndarray, list]:
    """The hand tracker flags pointing without delay but misses some; per
    event, the flag's onset or None."""
    seen = [rng.random() >= cfg.hands.p_missed_pointing for _ in events]
    flags = [(e.onset, e.end) for e, ok in zip(events, seen) if ok]
    return np.array(flags, dtype=float).reshape(-1, 2), [e.onset if ok else None for e, ok in zip(events, seen)]


def loss_intervals(rng, end: float, rate: float, median: float, sigma: float) -> np.ndarray:
    """Tracking-loss episodes: a Poisson process of log-normal lengths, merged."""
    n = rng.poisson(rate * end)
    starts = np.sort(rng.uniform(0.0, end, n))
    durs = _lognormal(rng, median, sigma, n)
    out = []
    for s, d in zip(starts, durs):
        s, e = _r(s), _r(min(s + d, end))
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


def rest_pose(rng, side: str, cfg) -> tuple[np.ndarray, np.ndarray]:
    hc = cfg.hands
    sign = 1.0 if side == "left" else -1.0
    tip = np.array(hc.rest_tip) * (1.0, sign, 1.0) + rng.normal(0.0, hc.rest_jitter, 3)
    yaw, pitch = rng.normal(0.0, hc.rest_direction_sd), 0.5 + rng.normal(0.0, hc.rest_direction_sd)
    direction = ray_direction(pitch, yaw)
    return tip, direction


def simulate_request(seed: np.random.SeedSequence, person: Person, objects: list[dict], target_id: str,
                     prev_target_id: str | None, request_id: int, cfg: SimulationConfig) -> RequestTimeline:
    """The whole behaviour of one request, from its own seed."""
    streams = {name: np.random.default_rng(s) for name, s in zip(STREAMS, seed.spawn(len(STREAMS)))}
    scene = _Scene(objects)
    target = scene.index[target_id]
    prev = scene.index[prev_target_id] if prev_target_id is not None else None
    sw = _speech_and_wizard(streams, person, scene, target, cfg)
    instances, head_int, point_int = _intended(streams, person, scene, target, sw, cfg)
    rh = streams["head"]
    nolink = None if cfg.timing_link else streams["nolink"]
    head = _fill_head(rh, person, scene, target, prev, head_int, sw, cfg, nolink)
    head_flags, head_flagged = _head_flags(rh, head, cfg)
    rp = streams["hands"]
    pointing = _accidental(rp, person, scene, target, sw, point_int, cfg)
    pointing_flags, point_flagged = {}, {}
    for s in ("left", "right"):
        pointing_flags[s], point_flagged[s] = _pointing_flags(rp, pointing[s], cfg)
    rest = {s: rest_pose(rp, s, cfg) for s in ("left", "right")}
    # pattern instances point at the events that serve them
    for i, e in enumerate(head):
        for k, inst in enumerate(e.links):
            inst["head_event"] = i
            inst["head_owner"] = k == 0  # its planned onset made the fixation; later ones were merged in
    n_head = len(head)
    offset = n_head
    for s in ("left", "right"):
        for i, e in enumerate(pointing[s]):
            for k, inst in enumerate(e.links):
                inst["point_event"] = offset + i
                inst["point_owner"] = k == 0
        offset += len(pointing[s])
    def lag(inst, t):
        return None if t is None else round(inst["speech_time"] - t, 4)

    for inst in instances:
        # when the anchor word first shows in the recogniser's hypothesis (what a
        # recording can time words by); None for the onset (voice activity) or a deleted word
        rec = sw["recognised"][inst["word"]] if inst["speech_event"] != "onset" else float("nan")
        inst["speech_recognised"] = None if rec != rec else round(float(rec), 4)
        k = inst["head_event"]
        inst["head_lag"] = lag(inst, head[k].onset) if k >= 0 else None
        # what a tracker shows: the onset of the flag (late by the detection delay; None if missed)
        inst["head_onset_flagged"] = head_flagged[k] if k >= 0 else None
        inst["head_lag_flagged"] = lag(inst, inst["head_onset_flagged"])
        inst.setdefault("head_owner", False)
        inst.setdefault("point_owner", False)
        if inst["point_event"] >= 0:
            side = inst["hand"]
            k = inst["point_event"] - n_head - (len(pointing["left"]) if side == "right" else 0)
            inst["point_lag"] = lag(inst, pointing[side][k].onset)
            inst["point_onset_flagged"] = point_flagged[side][k]
        else:
            inst["point_lag"] = inst["point_onset_flagged"] = None
        inst["point_lag_flagged"] = lag(inst, inst["point_onset_flagged"])
    rt = streams["tracking"]
    tc = cfg.tracking
    end = sw["end"]
    losses = {"head": loss_intervals(rt, end, tc.head_loss_rate, tc.head_loss_median, tc.loss_sigma)}
    for s in ("left", "right"):
        losses[s] = loss_intervals(rt, end, tc.hand_loss_rate, tc.hand_loss_median, tc.loss_sigma)
    hc = cfg.head
    drift = {
        "yaw": drift_params(rt, 3, hc.drift_amplitude, hc.drift_period),
        "pitch": drift_params(rt, 3, hc.drift_amplitude, hc.drift_period),
        "roll": drift_params(rt, 2, hc.roll_sd, hc.drift_period),
        "sway_x": drift_params(rt, 2, hc.sway_amplitude, hc.drift_period),
        "sway_y": drift_params(rt, 2, hc.sway_amplitude, hc.drift_period),
        "sway_z": drift_params(rt, 2, hc.sway_amplitude * 0.5, hc.drift_period),
    }
    # a small per-fixation offset of where the aim lands
    offsets = rh.normal(0.0, hc.aim_offset_sd, (len(head), 2))
    for e, o in zip(head, offsets):
        if e.kind != "robot":
            e.aim = (round(e.aim[0] + o[0], 4), round(e.aim[1] + o[1], 4), e.aim[2])
    return RequestTimeline(
        participant_id=person.participant_id, request_id=request_id, target_id=target_id, duration=end,
        words=sw["words"], phrases=sw["phrases"], hyp_times=sw["hyp_times"], hyp_texts=sw["hyp_texts"],
        wizard_times=sw["wizard_times"], wizard_ids=sw["wizard_ids"], rounds=sw["rounds"],
        head=head, head_flags=head_flags, pointing=pointing, pointing_flags=pointing_flags, losses=losses,
        head_position=np.asarray(person.head_position), drift=drift, rest=rest, patterns=instances,
    )


def head_aim_points(person: Person, events: list[Event]) -> np.ndarray:
    """(n, 3) points the head actually aims at: table points distorted by the
    person's bias and gain; the robot glance undistorted."""
    out = np.array([e.aim for e in events], dtype=float).reshape(-1, 3)
    table = np.array([e.kind != "robot" for e in events], dtype=bool)
    if table.any():
        out[table, :2] = distort(person.head_bias, person.head_gain, out[table, :2])
    return out
