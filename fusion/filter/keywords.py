"""Speech: keyword classification, incremental hypotheses, the unigram model.

Words are classified as *attribute* (a colour, shape or size value of the scene,
or a word of a synonym group holding one: :mod:`fusion.filter.vocabulary`),
*deictic* ("this", "that", "here", "there", ...) or *other*.
Only attribute words carry identity evidence: the unigram model scores each of
them by p(w | x), where x enters through its value of that word's attribute kind
(docs/model.md).  Deictic words and speech onset matter to the temporal prior.

BF+TP+SL reads a hypothesis's spatial phrases too, and with them the words that
describe a landmark ("next to the *blue* one"): those describe another object, so
its speech model scores only the target's *own* attribute words
(:meth:`KeywordClassifier.own_tokens`, ``fusion.filter.spatial_language.own_words``).
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from fusion.filter.spatial_language import own_words, phrase_table
from fusion.filter.vocabulary import ATTRIBUTE_KINDS, DEFAULT_VOCABULARY, Vocabulary

CLASSES = ("attribute", "deictic", "other")


@dataclass(frozen=True)
class Keyword:
    """A recognised keyword: its class, canonical form and, for attributes, kind."""

    word: str
    cls: str
    canonical: str = ""
    kind: str = ""


class KeywordClassifier:
    """Dictionary-based classifier for one scene.

    The attribute words are the scene's colour, shape and size values plus the
    words of the ``vocabulary``'s synonym groups that name one of them
    (:meth:`fusion.filter.vocabulary.Vocabulary.lookup`); its deictic words are the
    vocabulary's.
    """

    def __init__(self, objects_attributes: dict[str, list[str]], vocabulary: Vocabulary = DEFAULT_VOCABULARY):
        self.objects_attributes = objects_attributes
        self.vocabulary = vocabulary

    @classmethod
    def for_scene(cls, colour, shape, size, vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> "KeywordClassifier":
        return cls({"colour": list(colour), "shape": list(shape), "size": list(size)}, vocabulary)

    def _lookup(self) -> dict[str, tuple[str, str]]:
        cached = getattr(self, "_table", None)
        if cached is not None:
            return cached
        self._table = self.vocabulary.lookup(self.objects_attributes)
        self._deictic = frozenset(self.vocabulary.deictic)
        self._phrases = phrase_table(self.vocabulary.spatial)
        return self._table

    def lookup_table(self) -> dict[str, tuple[str, str]]:
        """{word: (canonical value, kind)}: the scene's attribute words."""
        return self._lookup()

    def classify(self, word: str) -> Keyword:
        table = self._lookup()
        if word in table:
            value, kind = table[word]
            return Keyword(word, "attribute", value, kind)
        if word in self._deictic:
            return Keyword(word, "deictic", word)
        return Keyword(word, "other")

    def attribute_tokens(self, text: str) -> Counter:
        """Multiset of (kind, canonical value) attribute tokens in a hypothesis."""
        table = self._lookup()
        return Counter(table[w][::-1] for w in text.split() if w in table)

    def own_tokens(self, text: str) -> Counter:
        """:meth:`attribute_tokens` of the words that may describe the target: a
        landmark's words ("next to the blue one", "between the red and the green
        one") left out (``fusion.filter.spatial_language.own_words``)."""
        table = self._lookup()
        return Counter(table[w][::-1] for w in own_words(text.split(), self._phrases) if w in table)

    def deictic_count(self, text: str) -> int:
        self._lookup()
        return sum(1 for w in text.split() if w in self._deictic)


def hypothesis_changes(texts, classifier: KeywordClassifier, own: bool = False):
    """Per row of a request, the attribute tokens added and removed relative to
    everything already scored (``own``: the target's own tokens only,
    :meth:`KeywordClassifier.own_tokens`).

    Each word is scored once although hypotheses repeat it; a revision that drops
    or replaces an earlier word retracts that word's evidence ("score what
    changed").  Returns two lists of Counters (added, removed), one per row.
    """
    tokens_of = classifier.own_tokens if own else classifier.attribute_tokens
    scored: Counter = Counter()
    added, removed = [], []
    previous = None
    for text in texts:
        if text == previous:
            added.append(Counter())
            removed.append(Counter())
            continue
        previous = text
        now = tokens_of(text)
        added.append(now - scored)
        removed.append(scored - now)
        scored = now
    return added, removed


def unigram_counts(requests) -> tuple[dict[str, Counter], dict[str, set], int]:
    """What :class:`UnigramModel` learns from (final attribute-token Counter, target
    attribute dict) pairs: per kind the Counter of (word, target value), the set of
    words and target values seen, and the number of requests."""
    counts: dict[str, Counter] = {k: Counter() for k in ATTRIBUTE_KINDS}
    vocab: dict[str, set] = {k: set() for k in ATTRIBUTE_KINDS}
    n_requests = 0
    for tokens, target in requests:
        n_requests += 1
        for kind in ATTRIBUTE_KINDS:
            vocab[kind].add(target[kind])
        for (kind, word), n in tokens.items():
            counts[kind][(word, target[kind])] += n
            vocab[kind].add(word)
    return counts, vocab, n_requests


class UnigramModel:
    """p(w | x) for attribute words, learned from training requests.

    For an attribute word of kind k (canonical value w) and an object whose value
    of kind k is v:  p(w | x) = (n_k(w, v) + alpha) / (N_k(v) + alpha |V_k|),
    where n_k(w, v) counts the kind-k words w recognised in training requests whose
    target has value v, N_k(v) their total, and V_k the kind-k vocabulary.
    """

    def __init__(self, smoothing: float = 1.0):
        self.smoothing = smoothing

    def fit(self, requests) -> "UnigramModel":
        """``requests``: iterable of (final attribute-token Counter, target attribute
        dict {kind: value}) pairs from the training participants."""
        return self.fit_counts(*unigram_counts(requests))

    def fit_counts(self, counts: dict[str, Counter], vocabulary: dict[str, set], n_requests: int) -> "UnigramModel":
        """Fit from :func:`unigram_counts` of the training requests (or sums of
        several participants' counts: a leave-one-out fold takes the study's total
        minus the held-out participant's, the same integers)."""
        if self.smoothing < 0:
            raise ValueError(f"smoothing must be >= 0, got {self.smoothing}")
        self.counts_ = {k: Counter(counts[k]) for k in ATTRIBUTE_KINDS}
        self.vocabulary_ = {k: sorted(vocabulary[k]) for k in ATTRIBUTE_KINDS}
        self.n_requests_ = int(n_requests)
        return self

    def log_prob(self, kind: str, word: str, values: np.ndarray) -> np.ndarray:
        """log p(w | x) for each object, given the objects' values of ``kind``."""
        counts = self.counts_[kind]
        vocab = set(self.vocabulary_[kind]) | {word} | set(values.tolist())
        alpha = self.smoothing
        out = np.empty(len(values))
        for i, v in enumerate(values):
            total = sum(n for (w, vv), n in counts.items() if vv == v)
            num = counts.get((word, v), 0) + alpha
            den = total + alpha * len(vocab)
            out[i] = np.log(num / den) if num > 0 else -np.inf
        return out

    def table(self, kind: str, values: np.ndarray) -> dict[str, np.ndarray]:
        """log p(w | x) for every word of the kind's vocabulary (fast lookups)."""
        words = set(self.vocabulary_[kind]) | set(values.tolist())
        return {w: self.log_prob(kind, w, values) for w in sorted(words)}
