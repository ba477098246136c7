"""The words the keyword classifier knows, from the data and a synonym table.

Attribute words.  A scene's colour, shape and size values (its objects.csv
columns) are always attribute words, each its own canonical form: whatever words
a dataset uses for its objects are understood without a table.  A *synonym
group* lists words of one attribute kind that mean the same ("red crimson
scarlet"); in a scene, every word of a group that holds exactly one of the
scene's values of that kind is an attribute word with that value as its
canonical form.  A group holding no scene value says nothing in that scene; one
holding two values of the scene (a dataset that tells "small" from "tiny") is
ambiguous there and only the values themselves count.

Deictic words point into space instead of describing ("this", "that", ...).

Answer phrases are how a person answers a preview of the robot's guess: a
*confirmation* ("yes", "yeah", "correct", ...) or a *rejection* ("no", "wrong",
"the other one", ...), one or more words each.  :meth:`Vocabulary.answer_in` reads
the words a person said after a preview started: a rejection phrase anywhere wins
(so that "not that one" is no), else a confirmation phrase is yes, else there is no
answer in them.  They never change the filter's words: a phrase may hold any word,
attribute or deictic.  "that one" and "this one" are not default confirmations: in
a clarification whose "no" the recogniser missed ("know, that one, the red one")
they would read as a yes; a lab whose people confirm that way adds them.

``DEFAULT_VOCABULARY`` is the documented table below (docs/model.md lists it); a
user extends it with a file (``Vocabulary.from_file``, ``mrfetch ... --vocabulary
FILE``), one group a line::

    # comment
    colour: red cherry          # joins the default group of "red"
    size: small teeny
    deictic: yonder
    spatial: left = on my left, port side    # RELATION = phrase, phrase ...
    confirm: sure, that one     # answer phrases: comma-separated, a phrase may have several words
    reject: not this

A line's words must be lowercase; a group that shares a word with another group
of the same kind (default or earlier line) is merged with it; a word may belong
to one kind only (attribute kinds and deictic alike).  Generic nouns ("block",
"one", "piece") are deliberately not attributes: they name no colour, shape or
size.  Nothing here knows the simulator: its people may say words that are in no
group (``demo.participants``'s out-of-table synonyms), as real people would.
"""
from __future__ import annotations

import hashlib
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

ATTRIBUTE_KINDS = ("colour", "shape", "size")
# The spatial relations (fusion.filter.spatial_language.RELATION_FAMILY has their families).
SPATIAL_RELATIONS = ("left", "right", "near", "far", "middle", "corner", "next", "same")
DEICTIC = "deictic"
ANSWER_KINDS = ("confirm", "reject")
KINDS = ATTRIBUTE_KINDS + (DEICTIC,) + ANSWER_KINDS
ANSWERS = {"confirm": "yes", "reject": "no"}  # what an answer phrase of each kind means

# The default synonym groups: common English words for colours, shapes and sizes
# of table-top objects.  Words that also have an everyday non-attribute use in
# requests ("middle", "back", "block", "one") are left out on purpose.
DEFAULT_GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("colour", ("red", "crimson", "scarlet", "ruby", "maroon")),
    ("colour", ("blue", "navy", "azure", "cobalt", "turquoise")),
    ("colour", ("green", "emerald", "lime", "olive")),
    ("colour", ("yellow", "golden", "gold", "lemon", "amber")),
    ("colour", ("orange", "tangerine")),
    ("colour", ("purple", "violet", "lilac", "magenta")),
    ("colour", ("pink", "rose")),
    ("colour", ("white", "ivory")),
    ("colour", ("black", "ebony")),
    ("colour", ("grey", "gray", "silver")),
    ("colour", ("brown", "tan", "beige")),
    ("shape", ("cylinder", "round", "circle", "circular", "cylindrical", "tube", "disc", "disk")),
    ("shape", ("cube", "square", "cubic", "box", "cubed")),
    ("shape", ("brick", "long", "rectangle", "rectangular", "oblong", "elongated")),
    ("shape", ("sphere", "ball", "spherical")),
    ("shape", ("pyramid", "triangle", "triangular")),
    ("size", ("small", "little", "tiny", "mini", "smaller", "smallest", "short")),
    ("size", ("large", "big", "huge", "giant", "larger", "largest", "bigger", "biggest")),
    ("size", ("medium", "mid-sized", "average")),
)
DEFAULT_DEICTIC: tuple[str, ...] = ("this", "that", "here", "there")
# The default spatial phrases per relation (fusion.filter.spatial_language): what
# a phrase *means* is learned from the data; this table only says which phrases
# say the same relation.  Matched longest first ("near the robot" before "near").
DEFAULT_SPATIAL: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("left", ("left", "leftmost", "left-hand", "further left")),
    ("right", ("right", "rightmost", "right-hand", "further right")),
    ("near", ("close to me", "closer to me", "closest to me", "near me", "nearer to me", "nearest to me",
              "nearest", "closest", "in front of me", "front")),
    ("far", ("near the robot", "close to the robot", "closer to the robot", "by the robot", "further away",
             "farther away", "far away", "furthest", "farthest", "at the back", "back", "behind")),
    ("middle", ("middle", "centre", "center", "central")),
    ("corner", ("corner",)),
    ("next", ("next to", "beside", "besides", "by the", "between")),
    ("same", ("same", "again", "previous", "as before")),
)
SPATIAL = "spatial"

# Answers to a preview (docs/interactive.md, "The answer"): common English ways to say
# yes and no to "is it this one?".  Not "right": "the one on the right" is a request.
DEFAULT_ANSWERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("confirm", ("yes", "yeah", "yep", "yup", "correct", "exactly", "perfect", "thanks", "thank you",
                 "that's it", "that is it", "that's the one")),
    ("reject", ("no", "nope", "not", "wrong", "the other", "other one", "not that", "not this")),
)

_WORD = re.compile(r"^[a-z0-9][a-z0-9'-]*$")


class VocabularyError(ValueError):
    """A vocabulary file that cannot be read; the message names the file and line."""


@dataclass(frozen=True)
class Vocabulary:
    """Synonym groups ((kind, words) pairs, words sorted), deictic words and spatial
    phrases ((relation, phrases) pairs, phrases sorted; a phrase is words joined by
    single spaces)."""

    groups: tuple[tuple[str, tuple[str, ...]], ...]
    deictic: tuple[str, ...]
    spatial: tuple[tuple[str, tuple[str, ...]], ...] = ()
    answers: tuple[tuple[str, tuple[str, ...]], ...] = DEFAULT_ANSWERS  # (kind, phrases), ANSWER_KINDS

    def __post_init__(self):
        for kind, phrases in self.answers:
            if kind not in ANSWER_KINDS:
                raise ValueError(f"answer phrases {phrases!r}: unknown kind {kind!r}; use one of {ANSWER_KINDS}")
        seen: dict[str, str] = {}
        for kind, words in self.groups:
            if kind not in ATTRIBUTE_KINDS:
                raise ValueError(f"synonym group {words!r}: unknown kind {kind!r}; use one of {ATTRIBUTE_KINDS}")
            for w in words:
                if seen.setdefault(w, kind) != kind:
                    raise ValueError(f"{w!r} is a {seen[w]} word and a {kind} word; a word has one kind")
        both = sorted(set(seen) & set(self.deictic))
        if both:
            raise ValueError(f"{', '.join(map(repr, both))}: both deictic and attribute words")
        said: dict[str, str] = {}
        for relation, phrases in self.spatial:
            if relation not in SPATIAL_RELATIONS:
                raise ValueError(f"spatial phrases {phrases!r}: unknown relation {relation!r}; use one of "
                                 f"{SPATIAL_RELATIONS}")
            for p in phrases:
                if said.setdefault(p, relation) != relation:
                    raise ValueError(f"spatial phrase {p!r} says {said[p]!r} and {relation!r}; a phrase has one "
                                     "relation")

    @classmethod
    def from_file(cls, path, base: "Vocabulary | None" = None) -> "Vocabulary":
        """``base`` (default: DEFAULT_VOCABULARY) extended by the groups of the file
        at ``path`` (format in the module's docstring).  Raises VocabularyError
        naming the file and line of the first problem."""
        base = DEFAULT_VOCABULARY if base is None else base
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise VocabularyError(f"{path}: cannot read the vocabulary file ({exc})") from None
        groups = [(kind, set(words), "the default table") for kind, words in base.groups]
        deictic = {w: "the default table" for w in base.deictic}
        spatial = {p: (rel, "the default table") for rel, phrases in base.spatial for p in phrases}
        answers = {kind: list(phrases) for kind, phrases in base.answers}
        answer_src = {p: (kind, "the default table") for kind, phrases in base.answers for p in phrases}
        for n, raw in enumerate(text.splitlines(), start=1):
            where = f"{path}:{n}"
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            kind, sep, rest = line.partition(":")
            kind = kind.strip()
            if not sep:
                raise VocabularyError(f"{where}: expected 'KIND: WORD WORD ...' (KIND one of {', '.join(KINDS)}), "
                                      f"got {raw.strip()!r}")
            if kind == SPATIAL:
                _spatial_line(where, rest, spatial)
                continue
            if kind not in KINDS:
                raise VocabularyError(f"{where}: unknown kind {kind!r}; use one of {', '.join(KINDS)} or "
                                      f"{SPATIAL}")
            if kind in ANSWER_KINDS:
                for phrase in (" ".join(p.split()) for p in rest.split(",")):
                    bad = [w for w in phrase.split() if not _WORD.match(w)]
                    if not phrase or bad:
                        raise VocabularyError(f"{where}: {phrase!r}: an answer phrase is one or more lowercase "
                                              "words, phrases separated by commas")
                    k, src = answer_src.setdefault(phrase, (kind, where))
                    if k != kind:
                        raise VocabularyError(f"{where}: {phrase!r} is already a {k} phrase ({src})")
                    if phrase not in answers.setdefault(kind, []):
                        answers[kind].append(phrase)
                continue
            words = rest.split()
            if not words:
                raise VocabularyError(f"{where}: no words after '{kind}:'")
            bad = [w for w in words if not _WORD.match(w)]
            if bad:
                raise VocabularyError(f"{where}: {', '.join(map(repr, bad))}: a word is lowercase letters, digits, "
                                      "' or - (one word each; the recogniser's hypotheses are lowercase)")
            for w in words:
                other = next(((k, src) for k, ws, src in groups if w in ws and k != kind), None)
                if kind == DEICTIC and other is None:
                    continue
                if other is not None or (kind != DEICTIC and w in deictic):
                    k, src = other if other is not None else (DEICTIC, deictic[w])
                    raise VocabularyError(f"{where}: {w!r} is already a {k} word ({src}); a word has one kind")
            if kind == DEICTIC:
                for w in words:
                    deictic.setdefault(w, where)
                continue
            merged, src = set(words), where
            keep = []
            for k, ws, s in groups:
                if k == kind and ws & merged:
                    merged |= ws
                    src = s
                else:
                    keep.append((k, ws, s))
            groups = keep + [(kind, merged, src)]
        return cls(tuple((k, tuple(sorted(ws))) for k, ws, _ in groups), tuple(sorted(deictic)),
                   spatial=_spatial_groups((p, rel) for p, (rel, _) in spatial.items()),
                   answers=tuple((k, tuple(sorted(answers.get(k, ())))) for k in ANSWER_KINDS))

    def lookup(self, values: Mapping[str, Iterable[str]]) -> dict[str, tuple[str, str]]:
        """{word: (canonical value, kind)} for a scene whose objects have the values
        ``values`` ({kind: iterable of values}).  Values first (each its own
        canonical form; for a value of two kinds, the first kind of ATTRIBUTE_KINDS),
        then every word of a group that holds exactly one scene value of its kind."""
        table: dict[str, tuple[str, str]] = {}
        scene = {kind: set(values.get(kind, ())) for kind in ATTRIBUTE_KINDS}
        for kind in ATTRIBUTE_KINDS:
            for value in sorted(scene[kind]):
                table.setdefault(value, (value, kind))
        for kind, words in self.groups:
            named = scene[kind].intersection(words)
            if len(named) != 1:
                continue  # no scene value (nothing to name) or two (ambiguous)
            value = next(iter(named))
            for w in words:
                table.setdefault(w, (value, kind))
        return table

    def answer_in(self, words) -> str | None:
        """What ``words`` (a list of lowercase words, or a text) answer to a preview:
        "no" where a rejection phrase is among them, else "yes" where a confirmation
        phrase is, else None (no answer in them)."""
        tokens = words.split() if isinstance(words, str) else list(words)
        found = {kind for kind, phrases in self.answers for p in phrases if _has_phrase(tokens, p.split())}
        if "reject" in found:
            return ANSWERS["reject"]
        return ANSWERS["confirm"] if "confirm" in found else None

    def fingerprint(self) -> str:
        """A short hash of the groups, deictic words and spatial phrases (the cache keys of
        what is fitted on the words; the answer phrases play no part in a fit)."""
        return hashlib.sha256(repr((self.groups, self.deictic, self.spatial)).encode()).hexdigest()[:16]


def _spatial_groups(pairs) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """(relation, sorted phrases) per relation, in SPATIAL_RELATIONS' order, from (phrase, relation) pairs."""
    by: dict[str, list[str]] = {}
    for p, rel in pairs:
        by.setdefault(rel, []).append(p)
    return tuple((rel, tuple(sorted(by[rel]))) for rel in SPATIAL_RELATIONS if rel in by)


def _spatial_line(where: str, rest: str, spatial: dict) -> None:
    """Add a ``spatial: RELATION = phrase, phrase ...`` line to ``spatial`` ({phrase: (relation, source)})."""
    relation, eq, phrases = rest.partition("=")
    relation = relation.strip()
    if not eq or relation not in SPATIAL_RELATIONS:
        raise VocabularyError(f"{where}: expected 'spatial: RELATION = phrase, phrase ...' (RELATION one of "
                              f"{', '.join(SPATIAL_RELATIONS)}), got {rest.strip()!r}")
    said = [" ".join(p.split()) for p in phrases.split(",")]
    if not all(said):
        raise VocabularyError(f"{where}: an empty phrase after 'spatial: {relation} =' (phrases are separated by commas)")
    for p in said:
        bad = [w for w in p.split() if not _WORD.match(w)]
        if bad:
            raise VocabularyError(f"{where}: {', '.join(map(repr, bad))}: a phrase's words are lowercase letters, "
                                  "digits, ' or -")
        old = spatial.get(p)
        if old is not None and old[0] != relation:
            raise VocabularyError(f"{where}: {p!r} already says {old[0]!r} ({old[1]}); a phrase has one relation")
        spatial.setdefault(p, (relation, where))


def _has_phrase(tokens: list[str], phrase: list[str]) -> bool:
    n = len(phrase)
    return any(tokens[i:i + n] == phrase for i in range(len(tokens) - n + 1))


DEFAULT_VOCABULARY = Vocabulary(tuple((k, tuple(sorted(ws))) for k, ws in DEFAULT_GROUPS),
                                tuple(sorted(DEFAULT_DEICTIC)), spatial=_spatial_groups(
                                    (p, rel) for rel, phrases in DEFAULT_SPATIAL for p in phrases))
