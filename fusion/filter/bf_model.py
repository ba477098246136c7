"""The BF model: what is learned from training participants, and the evidence it
feeds the filter.

Learned (scikit-learn conventions, attributes end in ``_``):
  precision_  modality -> diagonal precision (2,) of the spatial likelihood
  unigram_    the speech unigram model
  own_unigram_  the same fitted on the target's own words only, a landmark's
              ("next to the blue one") left out: BF+TP+SL's speech model
  language_   the spatial-language model (used by BF+TP+SL: :meth:`BFModel.language_evidence`)
The temporal prior adds its own evidence on top (fusion.temporal.tp_model).
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from fusion.config import FilterConfig
from fusion.filter import bayes
from fusion.filter.keywords import UnigramModel, unigram_counts
from fusion.filter.prepare import ParticipantRequests, training_rows
from fusion.filter.replay import ReplayBatch
from fusion.filter.spatial import MODALITIES, fit_precision, spatial_loglik
from fusion.filter.spatial_language import RELATIONS, SpatialLanguageModel, relation_counts
from fusion.filter.vocabulary import ATTRIBUTE_KINDS


def scored_points(points: dict[str, np.ndarray], fixation, config: FilterConfig) -> dict[str, np.ndarray]:
    """The table points the spatial likelihood sees, per modality (n, 2): with
    ``config.head_fixations_only`` the head only while the tracker reports a
    fixation (``fixation`` (n,) bool), unobserved (NaN) otherwise."""
    if not config.head_fixations_only:
        return points
    return {**points, "head": np.where(np.asarray(fixation)[:, None], points["head"], np.nan)}


def spatial_evidence(points: dict[str, np.ndarray], fixation, objects_xy: np.ndarray, precision: dict,
                     config: FilterConfig) -> np.ndarray:
    """(n, N) log-likelihood of head and hands per row (not yet time-weighted):
    :func:`spatial_loglik` of the :func:`scored_points` summed over the modalities."""
    seen = scored_points(points, fixation, config)
    ll = np.zeros((len(seen["head"]), len(objects_xy)))
    for m in MODALITIES:
        if np.isfinite(seen[m]).any():  # else it adds 0 everywhere: skipped, for the live filter's latency
            ll += spatial_loglik(seen[m], objects_xy, precision[m])
    return ll


def said_counts(part: ParticipantRequests) -> tuple[np.ndarray, np.ndarray]:
    """:func:`relation_counts` of a participant's requests: the relations of each
    request's last hypothesis, scored at the request's target."""
    if part.final_request is None:
        return relation_counts([])
    return relation_counts(([(RELATIONS[rel], bins)], int(part.target[r]))
                           for r, rel, bins in zip(part.final_request.tolist(), part.final_relation.tolist(),
                                                   part.final_bins))


@dataclass(frozen=True)
class WordStatistics:
    """The unigram counts of each participant's requests (:func:`unigram_counts`,
    integers) and their totals, so that a leave-one-participant-out fold's are the
    study's total minus the held-out participant's."""

    counts: list[dict[str, Counter]]  # per participant
    vocabulary: list[dict[str, set]]
    n_requests: list[int]
    total_counts: dict[str, Counter]
    vocabulary_counts: dict[str, Counter]  # per kind: word -> participants that have it

    @classmethod
    def of(cls, parts: list[ParticipantRequests], own: bool = False) -> "WordStatistics":
        """Of each request's last hypothesis: its attribute tokens (``own``: the
        target's own ones, ParticipantRequests.final_own_tokens), scored at its target."""
        counts, vocabulary, n_requests = [], [], []
        for p in parts:
            final = p.final_own_tokens if own else p.final_tokens
            c, v, n = unigram_counts((final[r], p.target_attributes(r)) for r in range(len(p.target)))
            counts.append(c)
            vocabulary.append(v)
            n_requests.append(n)
        total = {k: sum((c[k] for c in counts), Counter()) for k in ATTRIBUTE_KINDS}
        vocab_counts = {k: Counter(w for v in vocabulary for w in v[k]) for k in ATTRIBUTE_KINDS}
        return cls(counts, vocabulary, n_requests, total, vocab_counts)

    def fold(self, held: int | None = None) -> tuple[dict[str, Counter], dict[str, set], int]:
        """:func:`unigram_counts` of every participant's requests but ``held``'s."""
        if held is None:
            return self.total_counts, {k: set(self.vocabulary_counts[k]) for k in ATTRIBUTE_KINDS}, sum(self.n_requests)
        counts = {k: self.total_counts[k] - self.counts[held][k] for k in ATTRIBUTE_KINDS}
        vocab = {k: {w for w, n in (self.vocabulary_counts[k] - Counter(self.vocabulary[held][k])).items() if n > 0}
                 for k in ATTRIBUTE_KINDS}
        return counts, vocab, sum(self.n_requests) - self.n_requests[held]


@dataclass(frozen=True)
class BFStatistics:
    """What :meth:`BFModel.fit` reads from each participant, gathered once for a
    study, so that a leave-one-participant-out fold does not revisit the others.

    residuals: modality -> (n, 2) the rows' scored point minus the target's
    position, rows with both coordinates finite, participants in order
    (``owner[m]``: the participant of each row).  A fold takes the training rows
    by a mask: the same values in the same order as concatenating the training
    participants, so the precisions are bit-identical.  ``words``: the unigram
    counts of every attribute word; ``own_words``: of the target's own words only
    (a landmark's left out: BF+TP+SL's speech model).
    """

    participants: list[str]
    residuals: dict[str, np.ndarray]
    owner: dict[str, np.ndarray]
    words: WordStatistics
    own_words: WordStatistics
    relation_counts: list[tuple[np.ndarray, np.ndarray]] = ()  # per participant, spatial_language.relation_counts

    @classmethod
    def of(cls, parts: list[ParticipantRequests], config: FilterConfig) -> "BFStatistics":
        residuals, owner = {}, {}
        for m in MODALITIES:
            res, own = [], []
            for i, p in enumerate(parts):
                tgt_xy = p.objects_xy[np.repeat(p.target, np.diff(p.offsets))]
                r = (scored_points(p.points, p.fixation, config)[m] - tgt_xy).reshape(-1, 2)
                r = r[np.isfinite(r).all(axis=1)]  # fit_precision ignores the others
                res.append(r)
                own.append(np.full(len(r), i))
            residuals[m] = np.concatenate(res) if res else np.zeros((0, 2))
            owner[m] = np.concatenate(own) if own else np.zeros(0, int)
        return cls([p.participant_id for p in parts], residuals, owner, WordStatistics.of(parts),
                   WordStatistics.of(parts, own=True), [said_counts(p) for p in parts])

    def language_counts(self, held: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """:func:`relation_counts` of every participant's requests but ``held``'s."""
        keep = [c for i, c in enumerate(self.relation_counts) if i != held]
        if not keep:
            return relation_counts([])
        return sum(c[0] for c in keep), sum(c[1] for c in keep)

    def residuals_of(self, modality: str, held: int | None = None) -> np.ndarray:
        """The residual rows of every participant but ``held`` (None: all)."""
        r = self.residuals[modality]
        return r if held is None else r[training_rows(self.owner[modality], held)]

    def unigram_counts(self, held: int | None = None, own: bool = False
                       ) -> tuple[dict[str, Counter], dict[str, set], int]:
        """:func:`unigram_counts` of every participant's requests but ``held``'s
        (``own``: of the target's own words)."""
        return (self.own_words if own else self.words).fold(held)


class BFModel:
    """The control condition of the paper: Bayes filter with spatial and speech evidence."""

    def __init__(self, config: FilterConfig = FilterConfig()):
        self.config = config

    def fit(self, train: list[ParticipantRequests]) -> "BFModel":
        if not train:
            raise ValueError("BFModel.fit needs at least one training participant")
        return self.fit_statistics(BFStatistics.of(train, self.config))

    def fit_statistics(self, stats: "BFStatistics", held: int | None = None) -> "BFModel":
        """Fit on the participants of ``stats`` but ``held`` (None: all of them),
        as :meth:`fit` on that list would."""
        cfg = self.config
        keep = [i for i in range(len(stats.participants)) if i != held]
        if not keep:
            raise ValueError("BFModel.fit needs at least one training participant")
        self.precision_ = {m: fit_precision(stats.residuals_of(m, held), cfg.min_sigma_m) for m in MODALITIES}
        self.unigram_ = UnigramModel(cfg.unigram_smoothing).fit_counts(*stats.unigram_counts(held))
        self.own_unigram_ = UnigramModel(cfg.unigram_smoothing).fit_counts(*stats.unigram_counts(held, own=True))
        self.language_ = SpatialLanguageModel.of_config(cfg).fit_counts(*stats.language_counts(held))
        self.train_participants_ = [stats.participants[i] for i in keep]
        return self

    # -- evidence -----------------------------------------------------------------
    def continuous_loglik(self, part: ParticipantRequests) -> np.ndarray:
        """(n, N) log-likelihood per row of head and hands (not yet time-weighted)."""
        return spatial_evidence(part.points, part.fixation, part.objects_xy, self.precision_, self.config)

    def held_evidence(self, part: ParticipantRequests) -> np.ndarray:
        """cont[k]: row k-1's continuous log-likelihood weighted by the time it held
        (t[k] - t[k-1]) / evidence_time_s; 0 at a request's first row."""
        ll = self.continuous_loglik(part)
        cont = np.zeros_like(ll)
        w = part.dt / self.config.evidence_time_s
        cont[1:] = ll[:-1] * w[1:, None]  # dt is 0 at request starts, so nothing leaks across
        return cont

    def word_loglik(self, tables: dict, attributes: dict, added, removed, weight: float,
                    own: bool = False) -> np.ndarray:
        """(N,) evidence of one hypothesis change: sum of log p(w | x) over the
        attribute tokens added, minus those a revision retracted (``tables``: the
        scene's :meth:`UnigramModel.table` per kind, of ``own_unigram_`` with ``own``)."""
        unigram = self.own_unigram_ if own else self.unigram_
        out = np.zeros(len(next(iter(attributes.values()))))
        for sign, tokens in ((1.0, added), (-1.0, removed)):
            for (kind, word), count in tokens.items():
                lp = tables[kind].get(word)
                if lp is None:
                    lp = unigram.log_prob(kind, word, attributes[kind])
                out += sign * count * weight * lp
        # A retraction of a word that had probability 0 would be -(-inf): treat the
        # pair as never having happened (the object stays excluded by the add).
        out[np.isnan(out)] = -np.inf
        return out

    def speech_evidence(self, part: ParticipantRequests, own: bool = False) -> np.ndarray:
        """disc[k]: :meth:`word_loglik` of the hypothesis change at row k (``own``:
        of the target's own words, scored by ``own_unigram_``: BF+TP+SL's)."""
        disc = np.zeros((len(part.t), part.n_objects))
        unigram = self.own_unigram_ if own else self.unigram_
        tables = {k: unigram.table(k, part.attributes[k]) for k in part.attributes}
        w = self.config.speech_weight
        for k in np.unique(part.own_change_row if own else part.change_row).tolist():  # rows the words changed
            added, removed = part.changes(k, own=own)
            disc[k] = self.word_loglik(tables, part.attributes, added, removed, w, own=own)
        return disc

    def relation_evidence(self, part: ParticipantRequests) -> np.ndarray:
        """disc[k]: the spatial-language log-likelihood of row k's hypothesis minus
        that of the previous row's (0 where the hypothesis's relations and their
        candidates' bins did not change)."""
        disc = np.zeros((len(part.t), part.n_objects))
        if part.phrase_row is not None and len(part.phrase_row):
            ll = self.language_.log_ratio_[part.phrase_relation[:, None], part.phrase_bins]
            np.add.at(disc, part.phrase_row, part.phrase_sign[:, None] * ll)
        return disc

    def language_evidence(self, part: ParticipantRequests) -> np.ndarray:
        """disc[k]: BF+TP+SL's extra discrete evidence at row k, added to BF's
        (:meth:`speech_evidence`): :meth:`relation_evidence`, and its speech model in
        place of BF's, the target's own words scored by ``own_unigram_`` minus every
        word scored by ``unigram_`` (a landmark's words describe the landmark, which
        the relation scores, not the target).  Where BF's speech excludes an object
        (log p = -inf, only with unigram_smoothing 0) it stays excluded."""
        every = self.speech_evidence(part)
        own = self.speech_evidence(part, own=True)
        with np.errstate(invalid="ignore"):
            return self.relation_evidence(part) + np.where(np.isfinite(every), own - every, 0.0)

    def batch(self, parts: list[ParticipantRequests], extra_disc: list[np.ndarray] | None = None) -> ReplayBatch:
        """A ReplayBatch of all requests of ``parts`` (objects padded to the largest scene)."""
        return build_batch(parts, [self.held_evidence(p) for p in parts],
                           [self.speech_evidence(p) + (0 if extra_disc is None else extra_disc[i])
                            for i, p in enumerate(parts)], self.config)


def build_batch(parts, conts, discs, config: FilterConfig) -> ReplayBatch:
    N = max(p.n_objects for p in parts)
    R = sum(len(p.target) for p in parts)
    n = sum(len(p.t) for p in parts)
    cont = np.zeros((n, N))
    disc = np.zeros((n, N))
    active = np.zeros((R, N), bool)
    object_ids = np.full((R, N), "", dtype=object)
    t = np.empty(n)
    dt = np.empty(n)
    offsets = np.zeros(R + 1, np.int64)
    target = np.empty(R, np.int64)
    onset = np.empty(R)
    rate = np.empty(R)
    pid = np.empty(R, dtype=object)
    rid = np.empty(R, np.int64)
    row = 0
    r0 = 0
    for p, c, d in zip(parts, conts, discs):
        m, k = len(p.t), p.n_objects
        cont[row : row + m, :k] = c
        disc[row : row + m, :k] = d
        t[row : row + m] = p.t
        dt[row : row + m] = p.dt
        nr = len(p.target)
        offsets[r0 + 1 : r0 + nr + 1] = row + p.offsets[1:]
        active[r0 : r0 + nr, :k] = True
        object_ids[r0 : r0 + nr, :k] = p.object_ids
        target[r0 : r0 + nr] = p.target
        onset[r0 : r0 + nr] = p.onset
        rate[r0 : r0 + nr] = bayes.switch_rate(config.stay_prob, k, config.stay_period_s)
        pid[r0 : r0 + nr] = p.participant_id
        rid[r0 : r0 + nr] = p.request_ids
        row += m
        r0 += nr
    return ReplayBatch(pid, rid, offsets, t, dt, cont, disc, active, target, onset, rate, object_ids)
