"""Spatial language: "the red one on the left", "the one closer to me", "the same as before".

A *relation* (left, right, near, far, middle, corner, next, same) is said with one
of its phrases (``fusion.filter.vocabulary.Vocabulary.spatial``).  What a relation
means is learned from the training participants, not written here: for each
candidate object the relation's *family* gives an axis value (how far to the
speaker's left, how far from the speaker, ...), and each candidate gets a *bin*,
its position on the table along that axis (thirds of the scene) and its rank
among the objects the other words of the hypothesis still allow (the most, the
least, in between).  Per relation the model learns from the training requests
in which it was said

    g_r(b): the share of requests whose target fell in bin b,
    q_r(b): the share of all candidate objects of those requests in bin b,

and scores a candidate with the likelihood ratio log g_r(b_i) - log q_r(b_i)
(docs/model.md).  A phrase that is unrelated to the target (g = q) scores 0 for
everybody; people who mean "on the left" as "the leftmost of the red ones" make
g peak in the rank, people who mean "on the left half" in the position.  A
Dirichlet prior of strength ``FilterConfig.sl_prior_strength`` pseudo
requests centred on the relation's everyday sense (``PRIOR_DIRECTION``) covers
relations that training never saw.

Viewpoint: relations are the speaker's.  The person stands at -x facing +x and
their left is +y (the dataset spec's table frame): ``SPEAKER_FACING`` and
``SPEAKER_LEFT``.

Pure functions (:func:`find_relations`, :func:`phrase_bins`) with a small
estimator (:class:`SpatialLanguageModel`) on top.
"""
from __future__ import annotations

import numpy as np

from fusion.filter.vocabulary import ATTRIBUTE_KINDS, SPATIAL_RELATIONS

# The speaker's frame in the table frame (dataset spec: the participant at -x
# facing +x, their left +y).
SPEAKER_FACING = np.array([1.0, 0.0])
SPEAKER_LEFT = np.array([0.0, 1.0])

# Each relation's family: which axis value of a candidate its meaning is learned over.
RELATION_FAMILY: dict[str, str] = {
    "left": "lateral", "right": "lateral", "near": "depth", "far": "depth", "middle": "centre",
    "corner": "corner", "next": "neighbour", "same": "previous",
}
RELATIONS = SPATIAL_RELATIONS  # the vocabulary's, in its order
assert set(RELATION_FAMILY) == set(RELATIONS)
# The prior's everyday sense: +1 where the relation means a large axis value
# (further to the speaker's left, further from the speaker, nearer the centre,
# nearer a corner, nearer the named object, the previous target), -1 a small one.
PRIOR_DIRECTION: dict[str, int] = {
    "left": 1, "right": -1, "near": -1, "far": 1, "middle": 1, "corner": 1, "next": 1, "same": 1,
}
# Relations whose phrase names another object, a *landmark* ("next to the blue
# one"): the attribute words right after the phrase describe the landmark, not the
# target.  A two-landmark phrase ("between the red and the green one") describes
# two, joined by "and".
REFERRING = ("next",)
TWO_LANDMARKS = frozenset({("between",)})
REFERENCE_SPAN = 4  # words after a referring phrase (or its "and") that may describe its landmark
LANDMARK_NOUNS = frozenset({"one", "block", "piece"})
ENDS_REFERENCE = LANDMARK_NOUNS | {"and", "no", "yes"}
JOINS_LANDMARKS = "and"

N_POSITION = 3  # thirds of the scene along the axis
N_RANK = 3  # 0 the least, 1 in between, 2 the most along the axis, among the allowed objects
N_BINS = N_POSITION * N_RANK


def phrase_table(spatial_groups) -> dict[tuple[str, ...], str]:
    """{phrase as a word tuple: relation} from the vocabulary's (relation, phrases) groups."""
    return {tuple(p.split()): rel for rel, phrases in spatial_groups for p in phrases}


def phrase_spans(words: list[str], phrases: dict[tuple[str, ...], str]) -> list[tuple[str, int, int]]:
    """[(relation, first word, word after the phrase)] of every spatial phrase in
    ``words``: phrases match longest first, left to right, without overlap."""
    longest = max((len(p) for p in phrases), default=0)
    spans = []
    i = 0
    while i < len(words):
        for n in range(min(longest, len(words) - i), 0, -1):
            rel = phrases.get(tuple(words[i : i + n]))
            if rel is not None:
                spans.append((rel, i, i + n))
                i += n
                break
        else:
            i += 1
    return spans


def find_relations(words: list[str], phrases: dict[tuple[str, ...], str]) -> tuple[dict[str, int], set[int]]:
    """The relations said in a hypothesis (``words``): {relation: index of the word
    after its first phrase} (:func:`phrase_spans`), and the word indices the phrases
    cover.  A relation said twice counts once."""
    found: dict[str, int] = {}
    covered: set[int] = set()
    for rel, i, j in phrase_spans(words, phrases):
        found.setdefault(rel, j)
        covered.update(range(i, j))
    return found, covered


def landmark_words(words: list[str], phrases: dict[tuple[str, ...], str]) -> dict[str, list[int]]:
    """{referring relation: indices of the words that describe its landmark} in a
    hypothesis (``words``), for the first phrase of each referring relation
    (REFERRING): the up to REFERENCE_SPAN words after the phrase, up to a word of
    ENDS_REFERENCE or another phrase; after a two-landmark phrase ("between") one
    "and" (or "one and") goes on to a second landmark's up to REFERENCE_SPAN words.  These words
    name the landmark: the target's speech model does not score them
    (:func:`own_words`), the relation's landmark is the objects they match."""
    spans = phrase_spans(words, phrases)
    covered = {j for _, i, k in spans for j in range(i, k)}
    out: dict[str, list[int]] = {}
    for rel, i, k in spans:
        if rel not in REFERRING or rel in out:
            continue
        landmarks = 2 if tuple(words[i:k]) in TWO_LANDMARKS else 1
        span: list[int] = []
        j, taken = k, 0
        while j < len(words) and j not in covered:
            w = words[j]
            joined = w == JOINS_LANDMARKS or (w in LANDMARK_NOUNS and words[j + 1 : j + 2] == [JOINS_LANDMARKS])
            if landmarks > 1 and span and joined:  # "the red (one) and the green one": the second landmark
                landmarks, taken = landmarks - 1, 0
                j += 1 if w == JOINS_LANDMARKS else 2
                continue
            if w in ENDS_REFERENCE or taken == REFERENCE_SPAN:
                break
            span.append(j)
            taken += 1
            j += 1
        out[rel] = span
    return out


def own_words(words: list[str], phrases: dict[tuple[str, ...], str]) -> list[str]:
    """The words of a hypothesis that may describe the target itself: all but those
    that describe a landmark (:func:`landmark_words`).  BF+TP+SL's speech model
    scores the attribute words among these only."""
    named = {j for span in landmark_words(words, phrases).values() for j in span}
    return [w for j, w in enumerate(words) if j not in named]


def _axis_values(family: str, xy: np.ndarray, reference: np.ndarray | None, previous: int | None) -> np.ndarray | None:
    """(N,) each candidate's value along the family's axis (speaker's frame), or
    None where the relation cannot be scored (no named object, no previous target)."""
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    if family == "lateral":
        return xy @ SPEAKER_LEFT
    if family == "depth":
        return xy @ SPEAKER_FACING  # further from the speaker, who stands at -x
    if family == "centre":
        return -np.hypot(*(xy - 0.5 * (lo + hi)).T)
    if family == "corner":
        corners = np.array([[lo[0], lo[1]], [lo[0], hi[1]], [hi[0], lo[1]], [hi[0], hi[1]]])
        return -np.min(np.hypot(*(xy[:, None, :] - corners[None]).transpose(2, 0, 1)), axis=1)
    if family == "neighbour":
        if reference is None or not reference.any():
            return None
        d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        d[:, ~reference] = np.inf
        np.fill_diagonal(d, np.inf)  # the named object is another one
        v = -d.min(axis=1)
        return None if not np.isfinite(v).any() else np.where(np.isfinite(v), v, v[np.isfinite(v)].min())
    if family == "previous":
        if previous is None:
            return None
        v = np.zeros(len(xy))
        v[previous] = 1.0
        return v
    raise ValueError(f"unknown relation family {family!r}")


def bins_of(values: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """(N,) bin of each candidate: 3 * position third + rank class, where the
    position is the value's third of the scene's range and the rank is 2 for the
    largest value among the allowed objects and the candidate itself, 0 for the
    smallest, 1 otherwise (and 1 when the candidate is the only one)."""
    lo, hi = values.min(), values.max()
    span = hi - lo
    pos = np.ones(len(values), np.int64) if span <= 0 else np.minimum(
        (N_POSITION * (values - lo) / span).astype(np.int64), N_POSITION - 1)
    a = values[allowed]
    top, bottom = (a.max(), a.min()) if a.size else (-np.inf, np.inf)
    alone = ~allowed & (a.size == 0) | allowed & (a.size == 1)
    rank = np.ones(len(values), np.int64)
    rank[values >= top] = 2
    rank[values <= bottom] = 0
    rank[alone] = 1
    return N_RANK * pos + rank


def phrase_bins(text: str, phrases: dict, lookup: dict, xy: np.ndarray, attributes: dict,
                previous: int | None) -> list[tuple[str, np.ndarray]]:
    """[(relation, (N,) bins)] for the relations said in a hypothesis ``text``:
    ``phrases`` from :func:`phrase_table`, ``lookup`` the scene's attribute words
    ({word: (value, kind)}, Vocabulary.lookup), ``xy`` (N, 2) the objects' table
    positions, ``attributes`` {kind: (N,) values}, ``previous`` the slot of the
    previous request's target (None: none in this scene).  The allowed objects are
    those that match every attribute word outside the phrases and outside the words
    that name a referring relation's object (all of them when none match)."""
    words = text.split()
    found, covered = find_relations(words, phrases)
    if not found:
        return []
    landmarks = landmark_words(words, phrases)
    reference_words = {j for span in landmarks.values() for j in span}
    reference = None
    for rel in REFERRING:
        if rel in found:
            reference = _matching([words[j] for j in landmarks[rel]], lookup, attributes)
    own = [w for j, w in enumerate(words) if j not in covered and j not in reference_words]
    allowed = _matching(own, lookup, attributes)
    n = len(xy)
    if allowed is None or not allowed.any():
        allowed = np.ones(n, bool)
    out = []
    for rel in RELATIONS:
        if rel not in found:
            continue
        values = _axis_values(RELATION_FAMILY[rel], xy, reference if rel in REFERRING else None, previous)
        if values is not None:
            out.append((rel, bins_of(values, allowed)))
    return out


def _matching(words: list[str], lookup: dict, attributes: dict) -> np.ndarray | None:
    """(N,) the objects whose value of every kind named in ``words`` is one of the
    named values; None when no attribute word is among them."""
    named: dict[str, set] = {}
    for w in words:
        if w in lookup:
            value, kind = lookup[w]
            named.setdefault(kind, set()).add(value)
    if not named:
        return None
    n = len(next(iter(attributes.values())))
    keep = np.ones(n, bool)
    for kind in ATTRIBUTE_KINDS:
        if kind in named:
            keep &= np.isin(np.asarray(attributes[kind], dtype=object), list(named[kind]))
    return keep


def relation_counts(requests) -> tuple[np.ndarray, np.ndarray]:
    """What :class:`SpatialLanguageModel` learns from: ``requests`` an iterable of
    (list of (relation, bins) of the final hypothesis, target slot).  Returns
    (target counts, candidate counts), each (len(RELATIONS), N_BINS)."""
    target = np.zeros((len(RELATIONS), N_BINS))
    candidates = np.zeros((len(RELATIONS), N_BINS))
    for said, slot in requests:
        for rel, bins in said:
            r = RELATIONS.index(rel)
            target[r, bins[slot]] += 1
            candidates[r] += np.bincount(bins, minlength=N_BINS)
    return target, candidates


def prior_meaning(position_ratio: float, rank_ratio: float) -> np.ndarray:
    """(len(RELATIONS), N_BINS) the prior's tilt w_r(b) of each bin, the relation's
    everyday sense (PRIOR_DIRECTION): ``position_ratio`` between the far third and
    the near third of the axis, ``rank_ratio`` between the most and the least along
    it among the allowed objects."""
    pos = np.repeat(np.arange(N_POSITION) - 1.0, N_RANK)
    rank = np.tile(np.arange(N_RANK) - 1.0, N_POSITION)
    a, b = 0.5 * np.log(position_ratio), 0.5 * np.log(rank_ratio)
    d = np.array([PRIOR_DIRECTION[r] for r in RELATIONS], float)[:, None]
    return np.exp(d * (a * pos + b * rank))


class SpatialLanguageModel:
    """log g_r(b) - log q_r(b) per relation and bin, learned from training requests.

    ``fit_counts(target, candidates)`` with :func:`relation_counts` of the training
    participants (or sums of per-participant counts); ``log_ratio_`` is the learned
    (len(RELATIONS), N_BINS) table, ``n_said_`` the training requests per relation.
    Parameters (FilterConfig's ``sl_*``): ``prior_strength`` kappa, the prior meaning
    counts as that many training requests; ``prior_position_ratio`` and
    ``prior_rank_ratio`` its shape (:func:`prior_meaning`); ``weight`` the exponent on
    the likelihood ratio.
    """

    def __init__(self, prior_strength: float = 4.0, prior_position_ratio: float = 4.0, prior_rank_ratio: float = 4.0,
                 weight: float = 1.0):
        self.prior_strength = prior_strength
        self.prior_position_ratio = prior_position_ratio
        self.prior_rank_ratio = prior_rank_ratio
        self.weight = weight

    @classmethod
    def of_config(cls, config) -> "SpatialLanguageModel":
        """The model with a FilterConfig's ``sl_*`` parameters."""
        return cls(config.sl_prior_strength, config.sl_prior_position_ratio, config.sl_prior_rank_ratio,
                   config.sl_weight)

    def fit(self, requests) -> "SpatialLanguageModel":
        """``requests``: as :func:`relation_counts`."""
        return self.fit_counts(*relation_counts(requests))

    def fit_counts(self, target: np.ndarray, candidates: np.ndarray) -> "SpatialLanguageModel":
        target, candidates = np.asarray(target, float), np.asarray(candidates, float)
        if target.shape != (len(RELATIONS), N_BINS) or candidates.shape != target.shape:
            raise ValueError(f"counts must be ({len(RELATIONS)}, {N_BINS}) arrays, got {target.shape} and "
                             f"{candidates.shape}")
        for name in ("prior_strength", "prior_position_ratio", "prior_rank_ratio"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SpatialLanguageModel.{name} must be > 0, got {getattr(self, name)!r}")
        if not self.weight >= 0:
            raise ValueError(f"SpatialLanguageModel.weight must be >= 0, got {self.weight!r}")
        q = (candidates + 1.0) / (candidates.sum(axis=1, keepdims=True) + N_BINS)
        tilt = q * prior_meaning(self.prior_position_ratio, self.prior_rank_ratio)
        prior = tilt / tilt.sum(axis=1, keepdims=True)
        n = target.sum(axis=1, keepdims=True)
        g = (target + self.prior_strength * prior) / (n + self.prior_strength)
        self.n_said_ = n[:, 0].astype(np.int64)
        self.log_ratio_ = self.weight * (np.log(g) - np.log(q))
        return self

    def evidence(self, said: list[tuple[str, np.ndarray]], n_objects: int) -> np.ndarray:
        """(N,) log-likelihood of a hypothesis's relations (:func:`phrase_bins`)."""
        out = np.zeros(n_objects)
        for rel, bins in said:
            out += self.log_ratio_[RELATIONS.index(rel), bins]
        return out
