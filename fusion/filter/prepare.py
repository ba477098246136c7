"""Per-participant precomputation that does not depend on the training fold.

A participant is calibrated on their own calibration data only, so the mapped
table points of head and hands, the speech keyword changes and the request
layout are computed once per participant and reused by every fold and model.
"""
from __future__ import annotations

import warnings
from collections import Counter
from dataclasses import dataclass

import numpy as np

from fusion.data import Dataset
from fusion.filter.calibration import Calibration, CalibrationConfig, CalibrationFallbackWarning
from fusion.filter.keywords import ATTRIBUTE_KINDS, KeywordClassifier, hypothesis_changes
from fusion.filter.spatial_language import RELATIONS, phrase_bins, phrase_table
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary


def training_rows(owner: np.ndarray, held: int | None) -> np.ndarray:
    """Mask of the rows whose participant (``owner``, an index per row) is not
    ``held`` (None: every row): the one rule for a leave-one-participant-out
    fold's training rows, in BF's statistics and the temporal prior's."""
    owner = np.asarray(owner)
    return np.ones(len(owner), bool) if held is None else owner != held


@dataclass
class ParticipantRequests:
    """One participant's requests, prepared: numpy arrays only, per row or per
    request, so that they pickle (or are sent to a worker) as a few buffers.

    The speech hypotheses' attribute-token changes are sparse (hmmlearn's X +
    lengths style): change ``i`` adds ``change_count[i]`` (negative: retracts) of
    token ``tokens[change_token[i]]`` at row ``change_row[i]``; rows ascending, and
    within a row the added tokens, then the retracted ones, each in the order the
    Counters of :func:`fusion.filter.keywords.hypothesis_changes` hold them.  The
    texts are ``texts[text_code]``."""

    participant_id: str
    object_ids: np.ndarray  # (N,) str
    objects_xy: np.ndarray  # (N, 2)
    attributes: dict[str, np.ndarray]  # kind -> (N,) values
    request_ids: np.ndarray  # (R,)
    offsets: np.ndarray  # (R+1,) into this participant's rows
    t: np.ndarray  # (n,)
    dt: np.ndarray  # (n,) t[k] - t[k-1] within a request, 0 at a request's first row
    points: dict[str, np.ndarray]  # modality -> (n, 2) mapped table point, NaN = no information
    fixation: np.ndarray  # (n,) bool head fixation flag (missing -> False)
    pointing: dict[str, np.ndarray]  # hand -> (n,) bool pointing and tracked
    target: np.ndarray  # (R,) slot of the target object
    onset: np.ndarray  # (R,) speech onset time (first rising edge of `speaking`; 0 if none)
    speaking: np.ndarray  # (n,) bool
    tokens: np.ndarray  # (V,) object: the (kind, value) attribute tokens that occur
    change_row: np.ndarray  # (m,) int64
    change_token: np.ndarray  # (m,) int64 index into tokens
    change_count: np.ndarray  # (m,) int64, > 0 added, < 0 retracted
    deictic_new: np.ndarray  # (n,) number of deictic words newly recognised at the row
    final_tokens: list  # per request Counter of attribute tokens of the last hypothesis
    texts: np.ndarray  # (T,) str: the distinct hypotheses
    text_code: np.ndarray  # (n,) int32 index into texts
    calibration_fallback: dict[str, bool]
    # Spatial language (fusion.filter.spatial_language), sparse as the speech
    # changes: entry i scores relation RELATIONS[phrase_relation[i]] with the
    # candidates' bins phrase_bins[i] at row phrase_row[i], added (phrase_sign +1,
    # the new hypothesis's relations) or retracted (-1, the previous one's).
    # final_*: the relations of each request's last hypothesis (what training reads).
    phrase_row: np.ndarray = None  # (m,) int64
    phrase_relation: np.ndarray = None  # (m,) int64 index into RELATIONS
    phrase_bins: np.ndarray = None  # (m, N) int64
    phrase_sign: np.ndarray = None  # (m,) float
    final_request: np.ndarray = None  # (f,) int64
    final_relation: np.ndarray = None  # (f,) int64
    final_bins: np.ndarray = None  # (f, N) int64
    # BF+TP+SL's speech: the changes and final tokens of the target's own words only,
    # a landmark's words ("next to the blue one") left out
    # (fusion.filter.keywords.KeywordClassifier.own_tokens); as change_* and final_tokens.
    own_change_row: np.ndarray = None  # (m',) int64
    own_change_token: np.ndarray = None  # (m',) int64 index into tokens
    own_change_count: np.ndarray = None  # (m',) int64
    final_own_tokens: list = None

    @property
    def n_objects(self) -> int:
        return len(self.object_ids)

    @property
    def speech_text(self) -> np.ndarray:
        """(n,) str: each row's hypothesis."""
        return self.texts[self.text_code]

    @property
    def n_added(self) -> np.ndarray:
        """(n,) number of attribute tokens newly recognised at each row."""
        return np.bincount(self.change_row, weights=np.maximum(self.change_count, 0),
                           minlength=len(self.t)).astype(np.int64)

    def changes(self, k: int, own: bool = False) -> tuple[Counter, Counter]:
        """(added, removed) Counters of row ``k``, as hypothesis_changes gives them
        (``own``: of the target's own words, as ``hypothesis_changes(..., own=True)``)."""
        row, token, count = ((self.own_change_row, self.own_change_token, self.own_change_count) if own else
                             (self.change_row, self.change_token, self.change_count))
        a, b = np.searchsorted(row, [k, k + 1])
        added, removed = Counter(), Counter()
        for tok, c in zip(token[a:b].tolist(), count[a:b].tolist()):
            if c > 0:
                added[self.tokens[tok]] = c
            else:
                removed[self.tokens[tok]] = -c
        return added, removed

    @property
    def added(self) -> list:
        """Per row, the Counter of attribute tokens newly recognised (built on demand)."""
        return [self.changes(k)[0] for k in range(len(self.t))]

    @property
    def removed(self) -> list:
        """Per row, the Counter of attribute tokens retracted by a revision (built on demand)."""
        return [self.changes(k)[1] for k in range(len(self.t))]

    def target_attributes(self, r: int) -> dict[str, str]:
        s = self.target[r]
        return {k: self.attributes[k][s] for k in ATTRIBUTE_KINDS}


def speech_changes(texts: np.ndarray, offsets: np.ndarray, classifier: KeywordClassifier):
    """The speech arrays of :class:`ParticipantRequests` from each row's hypothesis:
    (tokens, change_row, change_token, change_count, deictic_new, final_tokens,
    distinct texts, text_code, own_change_row, own_change_token, own_change_count,
    final_own_tokens).  Only the rows where the hypothesis changes are
    classified (at sensor rate most rows repeat the previous one); the changes are
    :func:`fusion.filter.keywords.hypothesis_changes`' of those rows, which the
    repeats between them would not change; the own_* ones of the target's own words."""
    n = len(texts)
    new = np.ones(n, bool)
    if n:
        new[1:] = texts[1:] != texts[:-1]
        new[offsets[:-1][offsets[:-1] < n]] = True  # every request starts afresh
    runs = np.flatnonzero(new)
    index: dict[str, int] = {}
    code_of_run = np.fromiter((index.setdefault(x, len(index)) for x in texts[runs].tolist()), np.int32, len(runs))
    distinct = np.empty(len(index), dtype=object)
    distinct[:] = list(index)
    text_code = np.repeat(code_of_run, np.diff(np.append(runs, n))) if n else np.zeros(0, np.int32)
    token_id: dict[tuple, int] = {}
    rows, toks, counts = [], [], []
    own_rows, own_toks, own_counts = [], [], []
    deictic_new = np.zeros(n, dtype=np.int64)
    final_tokens, final_own = [], []
    for r in range(len(offsets) - 1):
        a, b = offsets[r], offsets[r + 1]
        lo, hi = np.searchsorted(runs, [a, b])
        starts = runs[lo:hi]
        run_texts = distinct[code_of_run[lo:hi]]
        added, removed = hypothesis_changes(run_texts, classifier)
        seen = 0
        for k, text, ad, rm in zip(starts.tolist(), run_texts.tolist(), added, removed):
            for sign, counter in ((1, ad), (-1, rm)):
                for tok, c in counter.items():
                    rows.append(k)
                    toks.append(token_id.setdefault(tok, len(token_id)))
                    counts.append(sign * c)
            d = classifier.deictic_count(text)
            deictic_new[k] = max(0, d - seen)
            seen = max(seen, d)
        final_tokens.append(classifier.attribute_tokens(texts[b - 1]) if b > a else Counter())
        # the target's own words (a landmark's left out), every token of which is among the above
        for k, ad, rm in zip(starts.tolist(), *hypothesis_changes(run_texts, classifier, own=True)):
            for sign, counter in ((1, ad), (-1, rm)):
                for tok, c in counter.items():
                    own_rows.append(k)
                    own_toks.append(token_id.setdefault(tok, len(token_id)))
                    own_counts.append(sign * c)
        final_own.append(classifier.own_tokens(texts[b - 1]) if b > a else Counter())
    tokens = np.empty(len(token_id), dtype=object)
    tokens[:] = list(token_id)
    return (tokens, np.asarray(rows, np.int64), np.asarray(toks, np.int64), np.asarray(counts, np.int64),
            deictic_new, final_tokens, distinct, text_code.astype(np.int32), np.asarray(own_rows, np.int64),
            np.asarray(own_toks, np.int64), np.asarray(own_counts, np.int64), final_own)


def previous_targets(target: np.ndarray) -> list:
    """Per request, the slot of the previous request's target (None for the first):
    what "the same as before" refers to, the request the person confirmed last."""
    return [None] + [int(s) for s in np.asarray(target)[:-1]]


def language_changes(texts: np.ndarray, offsets: np.ndarray, target: np.ndarray, vocabulary: Vocabulary,
                     lookup: dict, xy: np.ndarray, attributes: dict):
    """The spatial-language arrays of :class:`ParticipantRequests` (phrase_row,
    phrase_relation, phrase_bins, phrase_sign, final_request, final_relation,
    final_bins) from each row's hypothesis: at every row whose hypothesis changes the
    relations of the new hypothesis (:func:`phrase_bins`) are added and those of the
    previous one retracted, so that a row's evidence is the difference of the two
    hypotheses' scores (as the live filter computes it)."""
    phrases = phrase_table(vocabulary.spatial)
    n_obj = len(xy)
    rows, rels, bins, signs = [], [], [], []
    f_req, f_rel, f_bins = [], [], []
    previous = previous_targets(target)
    for r in range(len(offsets) - 1):
        a, b = int(offsets[r]), int(offsets[r + 1])
        said, text = [], None
        for k in range(a, b):
            if texts[k] == text:
                continue
            text = texts[k]
            now = phrase_bins(text, phrases, lookup, xy, attributes, previous[r])
            if len(now) == len(said) and all(x == y and (u == v).all() for (x, u), (y, v) in zip(now, said)):
                continue
            for sign, entries in ((1.0, now), (-1.0, said)):
                for rel, bb in entries:
                    rows.append(k)
                    rels.append(RELATIONS.index(rel))
                    bins.append(bb)
                    signs.append(sign)
            said = now
        for rel, bb in said:
            f_req.append(r)
            f_rel.append(RELATIONS.index(rel))
            f_bins.append(bb)

    def stack(x):
        return np.asarray(x, np.int64).reshape(len(x), n_obj)

    return (np.asarray(rows, np.int64), np.asarray(rels, np.int64), stack(bins), np.asarray(signs, float),
            np.asarray(f_req, np.int64), np.asarray(f_rel, np.int64), stack(f_bins))


def _runs_by_participant(pids: np.ndarray) -> dict[str, np.ndarray]:
    """Row indices of each participant in a participant_id column, found in one
    pass over the runs of equal ids (the rows of one participant are contiguous in
    a valid dataset, but need not be here)."""
    n = len(pids)
    if n == 0:
        return {}
    new = np.ones(n, bool)
    new[1:] = pids[1:] != pids[:-1]
    starts = np.flatnonzero(new)
    stops = np.append(starts[1:], n)
    spans: dict[str, list] = {}
    for p, a, b in zip(pids[starts].tolist(), starts.tolist(), stops.tolist()):
        spans.setdefault(p, []).append(np.arange(a, b))
    return {p: np.concatenate(v) for p, v in spans.items()}


def participant_datasets(dataset: Dataset) -> dict[str, Dataset]:
    """One Dataset per participant (their scene, rows and calibration), split in one
    pass per table: what :func:`prepare_participant` reads of a participant, small
    enough to send to a worker process."""
    dp = _runs_by_participant(dataset.datapoints["participant_id"])
    ob = _runs_by_participant(dataset.objects["participant_id"])
    cal = _runs_by_participant(dataset.calibration["participant_id"]) if dataset.calibration is not None else {}
    none = np.zeros(0, np.int64)
    out = {}
    for pid in dataset.participants:
        calibration = dataset.calibration.take(cal[pid]) if pid in cal else None
        out[pid] = Dataset(dataset.meta, dataset.objects.take(ob.get(pid, none)), dataset.datapoints.take(dp[pid]),
                           calibration, dataset.source)
    return out


def _bool(col: np.ndarray) -> np.ndarray:
    return np.asarray(col) == 1


def speech_onsets(speaking: np.ndarray, t: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """First rising edge of ``speaking`` per request (a request that starts
    speaking at its first row has its onset there); 0 when nobody spoke."""
    onset = np.zeros(len(offsets) - 1)
    for r in range(len(onset)):
        a, b = offsets[r], offsets[r + 1]
        s = speaking[a:b]
        hit = np.flatnonzero(s)
        onset[r] = t[a + hit[0]] if hit.size else t[a] if b > a else 0.0
    return onset


def prepare_participant(
    dataset: Dataset, pid: str, calibration_config: CalibrationConfig = CalibrationConfig(), quiet: bool = True,
    vocabulary: Vocabulary = DEFAULT_VOCABULARY,
) -> ParticipantRequests:
    objs = dataset.objects_of(pid)
    object_ids = np.asarray(objs["object_id"], dtype=object)
    xy = np.stack([objs["x"], objs["y"]], axis=1).astype(float)
    attributes = {k: np.asarray(objs[k], dtype=object) for k in ATTRIBUTE_KINDS}
    req_idx = dataset.requests.of_participant(pid)
    pieces = [np.arange(dataset.requests.offsets[k], dataset.requests.offsets[k + 1]) for k in req_idx]
    rows_index = np.concatenate(pieces) if pieces else np.zeros(0, np.int64)
    rows = dataset.datapoints.take(rows_index)
    lengths = np.array([len(p) for p in pieces], dtype=np.int64)
    offsets = np.r_[0, np.cumsum(lengths)].astype(np.int64)
    t = np.asarray(rows["t"], dtype=float)
    dt = np.zeros_like(t)
    if len(t):
        dt[1:] = np.diff(t)
        dt[offsets[:-1][lengths > 0]] = 0.0

    with warnings.catch_warnings():
        if quiet:
            warnings.simplefilter("ignore", CalibrationFallbackWarning)
        calib = Calibration(calibration_config).fit(dataset.calibration_of(pid), pid)
    points = {"head": calib.predict("head", rows)}
    pointing = {}
    for hand in ("left", "right"):
        p = calib.predict(hand, rows)
        on = _bool(rows[f"{hand}_pointing"]) & np.isfinite(p).all(axis=1)
        p[~on] = np.nan  # a hand that is not pointing is a null gesture
        points[hand] = p
        pointing[hand] = on
    fixation = _bool(rows["head_fixation"]) & np.isfinite(points["head"]).all(axis=1)
    speaking = _bool(rows["speaking"])

    slot_of = {o: i for i, o in enumerate(object_ids.tolist())}
    target = np.array([slot_of[rows["target_id"][offsets[r]]] for r in range(len(lengths))], dtype=np.int64)
    onset = speech_onsets(speaking, t, offsets)

    classifier = KeywordClassifier.for_scene(*(attributes[k] for k in ATTRIBUTE_KINDS), vocabulary=vocabulary)
    (tokens, change_row, change_token, change_count, deictic_new, final_tokens, texts, text_code, own_change_row,
     own_change_token, own_change_count, final_own_tokens) = speech_changes(
        np.asarray(rows["speech_text"], dtype=object), offsets, classifier)
    language = language_changes(np.asarray(rows["speech_text"], dtype=object), offsets, target, vocabulary,
                                classifier.lookup_table(), xy, attributes)
    return ParticipantRequests(
        participant_id=pid,
        object_ids=object_ids,
        objects_xy=xy,
        attributes=attributes,
        request_ids=np.asarray(dataset.requests.request_id[req_idx], dtype=np.int64),
        offsets=offsets,
        t=t,
        dt=dt,
        points=points,
        fixation=fixation,
        pointing=pointing,
        target=target,
        onset=onset,
        speaking=speaking,
        tokens=tokens,
        change_row=change_row,
        change_token=change_token,
        change_count=change_count,
        deictic_new=deictic_new,
        final_tokens=final_tokens,
        texts=texts,
        text_code=text_code,
        calibration_fallback=dict(calib.fallback_),
        own_change_row=own_change_row,
        own_change_token=own_change_token,
        own_change_count=own_change_count,
        final_own_tokens=final_own_tokens,
        **dict(zip(("phrase_row", "phrase_relation", "phrase_bins", "phrase_sign", "final_request", "final_relation",
                    "final_bins"), language)),
    )
