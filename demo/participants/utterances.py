"""What simulated people say, when, and what the speech recogniser makes of it.

People have their own words (SPOKEN_SYNONYMS, DEICTIC_WORDS): the robot's keyword
table (fusion.filter.vocabulary) is not consulted, so a word can be one the robot
does not know.  By default every synonym they use is in the robot's default table;
``SpeechConfig.p_unknown_synonym`` makes them say an out-of-table synonym
(``SpeechConfig.unknown_synonyms``) instead.  Spatial phrases are what a keyword
model cannot use (the paper's forced-decision cases); some even name another
block's colour.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo.participants.person import OPENERS, Person
from demo.participants.simulation_config import SpeechConfig
from robot_assets import catalog

FILLERS = ("um", "uh")
NOUNS = ("block", "one", "piece")
DEICTIC_PHRASES = ("this one", "that one", "the one here", "the one there", "right here", "over there",
                   "this", "that")
# {colour} is filled with a random colour: it names a neighbour, not the target.
SPATIAL_PHRASES = ("to the left", "on the right", "in the corner", "near the robot", "close to me",
                   "in the middle", "at the back", "the same as the previous one", "next to the {colour} one")
# Acknowledgements of a preview carry no deictic or attribute word: said while looking
# at the previewed block, "yes that one" would be a speech-locked look the truth does not list.
REJECTIONS = ("no the other one", "no wrong one", "no", "no the other", "nope the other one")
CONFIRMATIONS = ("yes", "yes thanks", "yes thank you", "yes perfect", "yes exactly")
GIVE_UPS = ("never mind", "forget it", "ok never mind", "let us skip it")  # no attribute or deictic word
# Recogniser confusions: sound-alike substitutions (others become a short function word).
CONFUSIONS = {
    "red": "read", "blue": "blew", "green": "grain", "yellow": "hello", "small": "fall",
    "large": "charge", "cube": "cute", "brick": "trick", "cylinder": "cinder", "this": "these",
    "that": "at", "here": "hear", "there": "their", "give": "live", "me": "be", "one": "won",
    "no": "know", "yes": "yeah", "big": "pig", "little": "middle", "round": "around",
}
GENERIC_CONFUSIONS = ("and", "a", "in", "on", "it")
# What people call a catalogue value besides its own word (a colour only by its name).
SPOKEN_SYNONYMS: dict[str, tuple[str, ...]] = {
    "small": ("little", "tiny"), "large": ("big",), "cylinder": ("round", "circle"), "cube": ("square",),
    "brick": ("long", "rectangle"),
}
# Words that point into space rather than describe the object.
DEICTIC_WORDS: tuple[str, ...] = ("this", "that", "here", "there")


@dataclass
class Word:
    text: str
    start: float
    end: float
    kind: str  # "attribute", "deictic" or "other" (vocabulary classes)
    about_target: bool  # an attribute word that describes the target
    round: int
    phrase: int


def word_kind(text: str, cfg: SpeechConfig | None = None) -> str:
    """What the person means a word as (the truth, whatever the robot knows)."""
    said = {w for ws in SPOKEN_SYNONYMS.values() for w in ws}
    if cfg is not None:
        said |= {w for _, ws in cfg.unknown_synonyms for w in ws}
    if text in catalog.COLOURS + catalog.SHAPES + catalog.SIZES or text in said:
        return "attribute"
    if text in DEICTIC_WORDS:
        return "deictic"
    return "other"


def _spell(rng, value: str, cfg: SpeechConfig) -> str:
    """The word said for an attribute value: with p_unknown_synonym an out-of-table
    synonym (no random draw at all when it is 0, so the default data are unchanged),
    else the catalogue word with p_canonical, else one of SPOKEN_SYNONYMS."""
    unknown = dict(cfg.unknown_synonyms).get(value, ())
    if cfg.p_unknown_synonym > 0 and unknown and rng.random() < cfg.p_unknown_synonym:
        return unknown[int(rng.integers(len(unknown)))]
    options = (value,) + SPOKEN_SYNONYMS.get(value, ())
    if len(options) == 1 or rng.random() < cfg.p_canonical:
        return options[0]
    return options[1 + int(rng.integers(len(options) - 1))]


def _noun_phrase(rng, person: Person, target: dict, boost: float, scale: float,
                 cfg: SpeechConfig) -> tuple[list[str], set[int], set[str]]:
    """'the small red cylinder' / 'the round yellow one' / 'the block'; returns
    words, the indices of words that describe the target and the kinds named."""
    def mention(p):
        return rng.random() < 1.0 - (1.0 - scale * p) ** boost

    words, about, kinds = ["the"], set(), set()
    if mention(person.p_size):
        about.add(len(words))
        kinds.add("size")
        words.append(_spell(rng, target["size"], cfg))
    shape_word = ""
    if mention(person.p_shape):
        shape_word = _spell(rng, target["shape"], cfg)
    if mention(person.p_colour):
        about.add(len(words))
        kinds.add("colour")
        words.append(_spell(rng, target["colour"], cfg))
    if shape_word:
        about.add(len(words))
        kinds.add("shape")
        words.append(shape_word)
        if shape_word != target["shape"]:  # an adjective synonym ("round") needs a noun
            words.append(NOUNS[int(rng.integers(len(NOUNS)))])
    else:
        words.append(NOUNS[int(rng.integers(len(NOUNS)))])
    return words, about, kinds


def describe(rng: np.random.Generator, person: Person, target: dict, clarification: bool,
             cfg: SpeechConfig, reject: bool | None = None, scene_rows: list[dict] | None = None,
             target_index: int | None = None, previous: int | None = None) -> dict:
    """One round's utterance as phrases of words, with what each part is for.
    A clarification (after a wrong preview, or a repeat while waiting) names
    more attributes; ``reject`` (default: ``clarification``) opens it with a
    rejection ("no not that one").  With ``cfg.spatial_share`` > 0 and the scene
    (``scene_rows``, the target's ``target_index``, the ``previous`` request's
    target) a share of the rounds carries a spatial phrase that is true of the
    target (:func:`true_spatial_phrase`) instead of today's unrelated one.

    Returns {"phrases": [[word, ...], ...], "about": set of (phrase, index) of
    target attribute words, "deictic": (phrase, index) or None, "point": bool}.
    """
    boost = cfg.clarification_attribute_boost if clarification else 1.0
    phrases: list[list[str]] = []
    about: set[tuple[int, int]] = set()
    if clarification if reject is None else reject:
        phrases.append(REJECTIONS[int(rng.integers(len(REJECTIONS)))].split())
    scale = 1.0 if clarification else cfg.first_attribute_scale
    np_words, np_about, np_kinds = _noun_phrase(rng, person, target, boost, scale, cfg)
    use_deictic = rng.random() < min(1.0, person.p_deictic * (cfg.clarification_deictic_boost if clarification else 1.0))
    has_attr = bool(np_about)
    first: list[str] = []
    if rng.random() < person.p_filler:
        first.append(FILLERS[int(rng.integers(len(FILLERS)))])
    if not clarification:
        opener = OPENERS[int(rng.choice(len(OPENERS), p=np.asarray(person.opener_weights)))]
        first += opener.split()
    deictic_phrase = DEICTIC_PHRASES[int(rng.integers(len(DEICTIC_PHRASES)))].split()
    if use_deictic and not has_attr:
        # "give me that one": the deictic phrase is the noun phrase
        base = len(first)
        first += deictic_phrase
        phrases.append(first)
        deictic_idx = (len(phrases) - 1, base + _first_deictic(deictic_phrase))
    else:
        base = len(first)
        first += np_words
        phrases.append(first)
        about |= {(len(phrases) - 1, base + i) for i in np_about}
        deictic_idx = None
        if use_deictic:
            if rng.random() < cfg.p_deictic_same_phrase:  # "... the red block this one" without a pause
                base = len(phrases[-1])
                phrases[-1] += deictic_phrase
            else:
                base = 0
                phrases.append(list(deictic_phrase))
            deictic_idx = (len(phrases) - 1, base + _first_deictic(deictic_phrase))
    # No draw at all with spatial_share 0: the default data are unchanged.
    if cfg.spatial_share > 0 and scene_rows is not None and rng.random() < cfg.spatial_share:
        true = true_spatial_phrase(rng, scene_rows, target_index, previous, np_kinds, cfg)
        if true:
            phrases.append(true)
    elif rng.random() < person.p_spatial:
        spatial = SPATIAL_PHRASES[int(rng.integers(len(SPATIAL_PHRASES)))]
        if "{colour}" in spatial:
            spatial = spatial.format(colour=catalog.COLOURS[int(rng.integers(len(catalog.COLOURS)))])
        phrases.append(spatial.split())
    point = deictic_idx is not None and rng.random() < person.p_point
    return {"phrases": phrases, "about": about, "deictic": deictic_idx, "point": point}


def true_relations(rows: list[dict], target: int, previous: int | None, kinds: set[str]) -> dict[str, list[str]]:
    """The relations true of the ``target`` (an index into the scene's ``rows``),
    from the speaker's viewpoint (standing at -x facing +x, their left +y), by
    style: "relative" (the most along an axis among the blocks that match the
    attribute ``kinds`` the person named, when two or more do) and "absolute" (the
    target's third of the table along an axis; the middle, a corner, the block next
    to it when it has another colour, the previous request's target)."""
    xy = np.array([[float(r["x"]), float(r["y"])] for r in rows])
    left, away = xy[:, 1], xy[:, 0]
    match = np.array([all(r[k] == rows[target][k] for k in kinds) for r in rows])
    out: dict[str, list[str]] = {"relative": [], "absolute": []}
    if match.sum() >= 2:
        for rel, v, most in (("left", left, True), ("right", left, False), ("near", away, False),
                             ("far", away, True)):
            a = v[match]
            if (v[target] >= a.max()) if most else (v[target] <= a.min()):
                out["relative"].append(rel)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    u = (xy[target] - lo) / np.where(hi > lo, hi - lo, 1.0)  # (away, left) in [0, 1]
    for rel, ok in (("left", u[1] > 2 / 3), ("right", u[1] < 1 / 3), ("near", u[0] < 1 / 3), ("far", u[0] > 2 / 3),
                    ("middle", bool(np.all(np.abs(u - 0.5) < 0.25))), ("corner", bool(np.all(np.abs(u - 0.5) > 0.25)))):
        if ok:
            out["absolute"].append(rel)
    d = np.hypot(*(xy - xy[target]).T)
    d[target] = np.inf
    nearest = int(np.argmin(d))
    if rows[nearest]["colour"] != rows[target]["colour"]:
        out["absolute"].append("next")
    if previous is not None and previous == target:
        out["absolute"].append("same")
    return out


# How people say each relation (relative: among the blocks that match; absolute: on the table).
RELATIVE_PHRASES: dict[str, tuple[str, ...]] = {
    "left": ("the left one", "the leftmost one", "the one further left"),
    "right": ("the right one", "the rightmost one", "the one further right"),
    "near": ("the one closer to me", "the nearest one"),
    "far": ("the one further away", "the one closer to the robot"),
}
ABSOLUTE_PHRASES: dict[str, tuple[str, ...]] = {
    "left": ("on the left", "on the left side", "to the left"),
    "right": ("on the right", "on the right side", "to the right"),
    "near": ("close to me", "in front of me"), "far": ("near the robot", "at the back"),
    "middle": ("in the middle",), "corner": ("in the corner",), "next": ("next to the {colour} one",),
    "same": ("the same as before", "the same one again"),
}
OPPOSITE = {"left": "right", "right": "left", "near": "far", "far": "near"}


def true_spatial_phrase(rng: np.random.Generator, rows: list[dict], target: int, previous: int | None,
                        kinds: set[str], cfg: SpeechConfig) -> list[str]:
    """Words of a spatial phrase true of the target (:func:`true_relations`):
    relative phrasing with ``cfg.p_relative_spatial`` when one is true, else
    absolute; with ``cfg.p_wrong_side`` the person says the opposite side (left for
    right, near for far).  Empty when nothing is true of the target."""
    options = true_relations(rows, target, previous, kinds)
    style = "relative" if options["relative"] and (not options["absolute"] or
                                                   rng.random() < cfg.p_relative_spatial) else "absolute"
    if not options[style]:
        return []
    rel = options[style][int(rng.integers(len(options[style])))]
    if rel in OPPOSITE and rng.random() < cfg.p_wrong_side:
        rel = OPPOSITE[rel]
    table = RELATIVE_PHRASES if style == "relative" else ABSOLUTE_PHRASES
    phrase = table[rel][int(rng.integers(len(table[rel])))]
    if "{colour}" in phrase:
        d = np.hypot(*(np.array([[float(r["x"]) - float(rows[target]["x"]), float(r["y"]) - float(rows[target]["y"])]
                                 for r in rows])).T)
        d[target] = np.inf
        phrase = phrase.format(colour=rows[int(np.argmin(d))]["colour"])
    return phrase.split()


def _first_deictic(words: list[str]) -> int:
    for i, w in enumerate(words):
        if w in DEICTIC_WORDS:
            return i
    raise AssertionError(f"no deictic word in {words}")


def confirmation(rng: np.random.Generator) -> list[list[str]]:
    return [CONFIRMATIONS[int(rng.integers(len(CONFIRMATIONS)))].split()]


def rejection(rng: np.random.Generator) -> list[str]:
    return REJECTIONS[int(rng.integers(len(REJECTIONS)))].split()


def give_up(rng: np.random.Generator) -> list[str]:
    return GIVE_UPS[int(rng.integers(len(GIVE_UPS)))].split()


def time_words(rng: np.random.Generator, phrases: list[list[str]], start: float, person: Person,
               cfg: SpeechConfig, round_index: int, about=frozenset()) -> tuple[list[Word], list[tuple[float, float]]]:
    """Word and phrase timing from ``start``: words with short gaps inside a
    phrase, pauses between phrases (voice activity off)."""
    words: list[Word] = []
    spans = []
    t = start
    for p, phrase in enumerate(phrases):
        if p:
            t += float(cfg.pause_median * np.exp(rng.normal(0.0, cfg.pause_sigma)))
        p_start = t
        for i, text in enumerate(phrase):
            if i:
                t += float(rng.uniform(*cfg.word_gap))
            dur = person.speech_rate * (cfg.word_base + cfg.word_per_char * len(text))
            dur *= float(np.exp(rng.normal(0.0, cfg.word_jitter_sigma)))
            words.append(Word(text, round(t, 3), round(t + dur, 3), word_kind(text, cfg), (p, i) in about,
                              round_index, p))
            t += dur
        spans.append((round(p_start, 3), round(t, 3)))
    return words, spans


class Recogniser:
    """Incremental dictation: one hypothesis update per recognised word, after a
    latency; substitutions (sound-alikes), deletions, and revisions that fix an
    earlier substitution at a later update.  The hypothesis covers everything
    said in the request so far."""

    def __init__(self, rng: np.random.Generator, cfg: SpeechConfig):
        self.rng = rng
        self.cfg = cfg
        self.tokens: list[str] = []  # current hypothesis
        self.truth: list[str] = []  # what was said, aligned with tokens
        self.pending: list[int] = []  # substituted token positions to be revised
        self.last = 0.0
        self.times: list[float] = []
        self.texts: list[str] = []
        self.word_update: list[float] = []  # per heard word: time it first appears (nan: deleted)
        self.first_shown: list[str] = []  # per heard word: how it first appears ("": deleted)

    def copy(self) -> "Recogniser":
        """Its state (what it has heard so far), without the random generator."""
        out = Recogniser(None, self.cfg)
        out.tokens, out.truth, out.pending = list(self.tokens), list(self.truth), list(self.pending)
        out.last, out.times, out.texts = self.last, list(self.times), list(self.texts)
        out.word_update = list(self.word_update)
        out.first_shown = list(self.first_shown)
        return out

    def hear(self, words: list[Word]) -> None:
        cfg, rng = self.cfg, self.rng
        for w in words:
            if rng.random() < cfg.p_delete:
                self.word_update.append(float("nan"))
                self.first_shown.append("")
                continue
            shown = w.text
            if rng.random() < cfg.p_substitute:
                shown = CONFUSIONS.get(w.text) or GENERIC_CONFUSIONS[int(rng.integers(len(GENERIC_CONFUSIONS)))]
            # earlier substitutions may be fixed now that more context is heard
            still = []
            for pos in self.pending:
                if rng.random() < cfg.p_revise:
                    self.tokens[pos] = self.truth[pos]
                else:
                    still.append(pos)
            self.pending = still
            self.tokens.append(shown)
            self.truth.append(w.text)
            if shown != w.text:
                self.pending.append(len(self.tokens) - 1)
            t = max(w.end + float(rng.uniform(*cfg.latency)), self.last + 0.01)
            t = round(t, 3)
            self.last = t
            self.times.append(t)
            self.texts.append(" ".join(self.tokens))
            self.word_update.append(t)
            self.first_shown.append(shown)
