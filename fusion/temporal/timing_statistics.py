"""The timing statistics the temporal priors are fitted from: every training
participant's recognition delays and lag vectors, gathered once per study so that each
leave-one-participant-out fold is a selection of rows (:class:`TimingStatistics`), with
the fixed-seed caps that keep a large study's fits the same size (:func:`capped_rows`)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fusion.filter.prepare import ParticipantRequests, training_rows
from fusion.temporal.features import (
    EVENT_TYPES,
    TimingFeatures,
    median_delay,
    pair_candidates,
    recognition_delays,
)

# A fold fits each GMM on at most this many vectors, so that it costs the same however
# many participants train it.  The default study (30 participants, seeds 0-4) has at
# most 1397 a type (attribute events, seed 4), so it is never subsampled; a larger study
# is (capped_rows; docs/benchmarks.md, "The 10x study").
MAX_BACKGROUND_SAMPLES = 1500
MAX_INTENTIONAL_SAMPLES = 1500
# A lag dimension enters an event type's prior only if it is observed at least
# this often among both the intentional and the accidental training vectors;
# otherwise that modality is left out of the prior (marginalised) for that type.
MIN_DIM_OBSERVATIONS = 10


PAIRING_REFINEMENTS = 3  # mode-seeking steps of a word type's pairing offset
PAIRING_BANDWIDTH_S = 0.1  # kernel width of the mode of the intentional head lags


def _mode(x: np.ndarray, bandwidth: float = PAIRING_BANDWIDTH_S) -> float:
    """Mode of a Gaussian kernel density of x (on a 10 ms grid)."""
    grid = np.arange(-1.0, 3.0 + 1e-9, 0.01)
    dens = np.zeros_like(grid)
    for a in range(0, len(x), 2048):
        z = (grid[:, None] - x[None, a : a + 2048]) / bandwidth
        dens += np.exp(-0.5 * z * z).sum(axis=1)
    return float(grid[np.argmax(dens)])


# The pairing offsets' density is taken on at most this many of a type's events, as
# the GMMs: the default study has at most 1379 a type.
MAX_PAIRING_SAMPLES = 1500


def participant_ranks(n_participants: int, seed: int) -> np.ndarray:
    """A fixed-seed order of a study's participants (rank of each), the order in
    which :func:`capped_rows` takes them."""
    return np.random.default_rng(seed).permutation(n_participants)


def capped_rows(owner: np.ndarray, cap: int, rank: np.ndarray) -> np.ndarray:
    """Positions (ascending) of at most ``cap`` of the rows whose participants are
    ``owner``: whole participants in the order of ``rank``, then the first rows of
    the last one taken.  All rows where there are no more than ``cap``.

    The subsample does not depend on which participant a fold holds out unless that
    participant is among those taken, so most folds of a large study fit their
    priors on the same rows (and a fit can be reused: TPModel.fit_statistics's
    ``fits``); the held-out participant is never among them."""
    owner = np.asarray(owner)
    if len(owner) <= cap:
        return np.arange(len(owner))
    return np.sort(np.lexsort((np.arange(len(owner)), rank[owner]))[:cap])


def _pad_candidates(C: np.ndarray, K: int) -> np.ndarray:
    """Candidates (..., k) padded with NaN to K: pair_candidates never picks a NaN
    over a finite one, and picks the first (as before padding) when all are NaN."""
    if C.shape[-1] == K:
        return C
    return np.concatenate([C, np.full(C.shape[:-1] + (K - C.shape[-1],), np.nan)], axis=-1)


@dataclass(frozen=True)
class TimingStatistics:
    """What the temporal prior's fit reads from each participant, gathered once for
    a study, so that a leave-one-participant-out fold selects its training rows by
    a mask instead of revisiting every participant (same values, same order as the
    training participants' lists: the fits are bit-identical).

    delays, delay_owner: :func:`recognition_delays` of every participant, concatenated.
    pairing[e]: (head candidates (n, K) of the target, owner (n,)) of the type's
    events with at least one finite candidate (learn_pairing_delays).
    intentional[e] / accidental[e]: (X (n, 3) paired at offset 0, C (n, 3, K)
    candidates, observed (n, 3): a finite candidate, owner (n,)) of the target's (every other object's) lag vectors of
    the type's events that have something observed (training_samples).
    """

    n_participants: int
    delays: np.ndarray
    delay_owner: np.ndarray
    pairing: tuple
    intentional: tuple
    accidental: tuple

    @classmethod
    def of(cls, parts: list[ParticipantRequests], feats: list[TimingFeatures]) -> "TimingStatistics":
        delays = [recognition_delays(p) for p in parts]
        K = max([f.C.shape[-1] for f in feats if f.C is not None] or [1])
        pairing, intentional, accidental = [], [], []
        for e in range(len(EVENT_TYPES)):
            cand, cand_own, rows = [], [], {True: ([], [], []), False: ([], [], [])}
            for i, (p, f) in enumerate(zip(parts, feats)):
                sel = np.flatnonzero(f.etype == e)
                if not sel.size:
                    continue
                tgt = p.target[f.request[sel]]
                X = f.X[sel]
                # no candidates kept: X is the only one, whatever the offset
                C = _pad_candidates(f.C[sel] if f.C is not None else X[..., None], K)
                if f.C is not None:
                    c = C[np.arange(len(sel)), tgt, 0]
                    c = c[np.isfinite(c).any(axis=1)]  # the others pair with nothing
                    cand.append(c)
                    cand_own.append(np.full(len(c), i))
                mask = np.zeros(X.shape[:2], bool)
                mask[np.arange(len(sel)), tgt] = True
                for intent, pick in ((True, mask), (False, ~mask)):
                    x, c = X[pick], C[pick]
                    keep = np.isfinite(c).any(axis=(1, 2))  # a row's paired lags are finite where a candidate is
                    rows[intent][0].append(x[keep])
                    rows[intent][1].append(c[keep])
                    rows[intent][2].append(np.full(int(keep.sum()), i))
            cat = lambda a, shape: np.concatenate(a) if a else np.zeros(shape)  # noqa: E731
            pairing.append((cat(cand, (0, K)), cat(cand_own, (0,)).astype(int)))
            for intent, out in ((True, intentional), (False, accidental)):
                xs, cs, own = rows[intent]
                C = cat(cs, (0, 3, K))
                out.append((cat(xs, (0, 3)), C, np.isfinite(C).any(axis=-1), cat(own, (0,)).astype(int)))
        return cls(len(parts), np.concatenate(delays) if delays else np.zeros(0),
                   np.concatenate([np.full(len(d), i) for i, d in enumerate(delays)]).astype(int) if delays
                   else np.zeros(0, int), tuple(pairing), tuple(intentional), tuple(accidental))

    def recognition_delay(self, held: int | None = None, rank: np.ndarray | None = None,
                          max_samples: int | None = None) -> float:
        """:func:`recognition_delay` of every participant but ``held``; with
        ``max_samples``, of at most that many requests (:func:`capped_rows`)."""
        train = training_rows(self.delay_owner, held)
        delays = self.delays[train]
        if max_samples is not None:
            delays = delays[capped_rows(self.delay_owner[train], max_samples, rank)]
        return median_delay(delays)

    def pairing_delays(self, held: int | None = None, rank: np.ndarray | None = None,
                       max_samples: int | None = None) -> np.ndarray:
        """:func:`learn_pairing_delays` of every participant but ``held``; with
        ``max_samples``, each type's density on at most that many events
        (:func:`capped_rows` in the participant order ``rank``, only where there are more)."""
        delays = np.zeros(len(EVENT_TYPES))
        start = self.recognition_delay(held, rank, max_samples)
        for e, name in enumerate(EVENT_TYPES):
            if name == "onset":
                continue
            cand, owner = self.pairing[e]
            train = training_rows(owner, held)
            cand = cand[train]
            if max_samples is not None:
                cand = cand[capped_rows(owner[train], max_samples, rank)]
            d = start
            for _ in range(PAIRING_REFINEMENTS):
                # pair_candidates' rule on the target's head lags (the nearest to d; ties: the earliest)
                dist = np.abs(cand - d)
                h = np.take_along_axis(cand, np.argmin(np.where(np.isnan(dist), np.inf, dist), axis=1)[:, None], 1)[:, 0]
                h = h[np.isfinite(h)]
                if len(h) < 10:
                    break
                d = _mode(h)
            delays[e] = d
        return delays

    def samples(self, name: str, intentional: bool, delays=None, held: int | None = None,
                rows: np.ndarray | None = None) -> np.ndarray:
        """The type's intentional (or accidental) lag vectors (n, 3) of every
        participant but ``held``, paired with ``delays`` (:meth:`TimingFeatures.paired`'s
        rule), as :func:`training_samples`; ``rows``: only those of them (indices)."""
        e = EVENT_TYPES.index(name)
        X, C, _, owner = (self.intentional if intentional else self.accidental)[e]
        idx = np.flatnonzero(training_rows(owner, held))
        if rows is not None:
            idx = idx[rows]
        if delays is None or not np.any(delays):
            return X[idx]
        # pair_candidates pairs (events, objects, 3, K): one row per event here
        return pair_candidates(C[idx][:, None], np.full(len(idx), float(np.asarray(delays, float)[e])))[:, 0]

    def of_training(self, name: str, intentional: bool, held: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3) which lags of :meth:`samples` are observed (the same whatever the
        offset: a lag is paired with a finite candidate where there is one), and the
        participant of each of its rows."""
        e = EVENT_TYPES.index(name)
        _, _, observed, owner = (self.intentional if intentional else self.accidental)[e]
        train = training_rows(owner, held)
        return observed[train], owner[train]


def learn_pairing_delays(parts, feats) -> np.ndarray:
    """Per event type, the offset at which a speech event is paired with an
    object's intervals (docs/model.md, "Pairing").  The onset is timed by voice
    activity: offset 0.  A word is timed when the recogniser shows it, later than
    it was spoken, and a quick next word's look can then be nearer: its offset
    starts at the recognition delay measured without labels (speech onset to the
    first recognised word) and moves to the mode of the target's head lags under
    the current pairing, a few times (training data only)."""
    return TimingStatistics.of(parts, feats).pairing_delays()


def training_samples(parts, feats, delays=None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Intentional and accidental lag vectors per event type from labelled requests."""
    stats = TimingStatistics.of(parts, feats)
    return {name: (stats.samples(name, True, delays), stats.samples(name, False, delays)) for name in EVENT_TYPES}
