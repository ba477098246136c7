"""BF+TP and BF+TP+OA: the temporal prior as extra discrete evidence.

For a speech event of type e scored at row k and each object i with lag vector
x_i (observed sub-vector of (dT_h, dT_l, dT_r)):

    log L_i = tp_weight * [ log g_e(x_i) - log q_e(x_i) ]

g_e is the GMM of intentional lags (events of the target, labelled on training
data), q_e a GMM of accidental lags (the same pairing rule applied to every other
object), both marginalised over the missing entries.  An object with no interval
in the window gets log L_i = 0.  docs/model.md explains why the likelihood ratio,
and why presence alone is not scored.

Online adaptation (OA): after each resolved request of the person being served,
the intentional lag vectors of that request (its target is now known) are added
to per-event-type MAP sufficient statistics; the next request uses the GMMs
re-adapted from the population prior (Reynolds et al. 2000).  The paper's OA
adapts the means of g_e with r = 16 and keeps q_e; an :class:`Adaptation` may also
adapt the covariances and q_e (from the other objects' lags of the request), with
another r.  BF+TP+OA* chooses its Adaptation among ADAPTATION_CANDIDATES by
leave-one-participant-out over the training participants (:meth:`TPModel.select_adaptation`).
"""
from __future__ import annotations

import hashlib
import warnings

import numpy as np
from scipy import stats

from fusion.config import ADAPTATION_CANDIDATES, LANGUAGE_MODELS, Adaptation, FilterConfig
from fusion.filter.bf_model import BFModel, BFStatistics, build_batch
from fusion.filter.prepare import ParticipantRequests
from fusion.filter.replay import replay
from fusion.temporal.features import EVENT_TYPES, TimingFeatures
from fusion.temporal.gmm import TemporalGMM
from fusion.temporal.map_adapt import (
    MapAdapter,
    SufficientStatistics,
    adapted_parameters,
    default_covariance_floor,
    grouped_statistics,
    stacked_log_density,
)
from fusion.temporal.timing_statistics import (
    MAX_BACKGROUND_SAMPLES,
    MAX_INTENTIONAL_SAMPLES,
    MAX_PAIRING_SAMPLES,
    MIN_DIM_OBSERVATIONS,
    TimingStatistics,
    capped_rows,
    participant_ranks,
)


class TemporalPriorWarning(UserWarning):
    """An event type had too few training samples for a prior and is not scored."""


class TPModel:
    """BF plus the temporal prior; ``adapt=True`` at evidence time gives BF+TP+OA."""

    def __init__(self, config: FilterConfig = FilterConfig(), n_components_range=(1, 2, 3), random_state: int = 0,
                 tol: float = 1e-3, max_iter: int = 100, n_init: int = 1):
        # EM stops as scikit-learn's GaussianMixture does by default (tol 1e-3 on the
        # mean log-likelihood, at most 100 iterations): a fold fits 18 mixtures.
        self.config = config
        self.n_components_range = n_components_range
        self.random_state = random_state
        self.tol = tol
        self.max_iter = max_iter
        self.n_init = n_init

    def fit(self, train: list[ParticipantRequests], feats: list[TimingFeatures]) -> "TPModel":
        if len(train) != len(feats):
            raise ValueError("TPModel.fit: one TimingFeatures per training participant is needed")
        if not train:
            raise ValueError("TPModel.fit needs at least one training participant")
        return self.fit_statistics(BFStatistics.of(train, self.config), TimingStatistics.of(train, feats))

    def fit_statistics(self, bf: BFStatistics, timing: TimingStatistics, held: int | None = None,
                       fits: dict | None = None) -> "TPModel":
        """Fit on the participants of the statistics but ``held`` (None: all), as
        :meth:`fit` on that list would: a leave-one-participant-out fold gathers
        nothing from the training participants, it masks the study's rows.

        ``fits``: a dict kept between folds (one per process) in which each GMM fit
        is stored with its training vectors; a fold whose vectors are equal to a
        stored fit's takes that fit (the same parameters a new fit would give: the
        fit is a deterministic function of the vectors).  Only capped fits are
        stored: only studies above the caps have such folds (:func:`capped_rows`)."""
        self.bf_ = BFModel(self.config).fit_statistics(bf, held)
        rank = participant_ranks(timing.n_participants, self.random_state)
        self.delays_ = timing.pairing_delays(held, rank, MAX_PAIRING_SAMPLES)
        self.gmms_: dict[str, TemporalGMM] = {}
        self.background_: dict[str, TemporalGMM] = {}
        self.n_samples_: dict[str, tuple[int, int]] = {}
        self.dims_: dict[str, np.ndarray] = {}
        self.observed_counts_: dict[str, list[int]] = {}
        for name in EVENT_TYPES:
            (oi, own_i), (oa, own_a) = timing.of_training(name, True, held), timing.of_training(name, False, held)
            self.n_samples_[name] = (len(oi), len(oa))
            dims = np.flatnonzero((oi.sum(axis=0) >= MIN_DIM_OBSERVATIONS) & (oa.sum(axis=0) >= MIN_DIM_OBSERVATIONS))
            if not dims.size:
                warnings.warn(f"temporal prior for {name!r} events not fitted (no modality observed "
                              f"{MIN_DIM_OBSERVATIONS} times); they are not scored", TemporalPriorWarning, stacklevel=2)
                continue
            # the rows with something observed in the prior's dimensions, subsampled
            # before pairing: only the rows fitted are paired
            eligible_i = np.flatnonzero(oi[:, dims].any(axis=1))
            eligible_a = np.flatnonzero(oa[:, dims].any(axis=1))
            ri = eligible_i[capped_rows(own_i[eligible_i], MAX_INTENTIONAL_SAMPLES, rank)]
            ra = eligible_a[capped_rows(own_a[eligible_a], MAX_BACKGROUND_SAMPLES, rank)]
            xi = timing.samples(name, True, self.delays_, held, ri)[:, dims]
            xa = timing.samples(name, False, self.delays_, held, ra)[:, dims]
            try:
                # only a capped fit can recur in another fold: an uncapped one holds
                # every training participant, a different set in each fold
                g = self._fit_gmm(xi, fits if len(ri) < len(eligible_i) else None)
                q = self._fit_gmm(xa, fits if len(ra) < len(eligible_a) else None)
            except ValueError as exc:
                warnings.warn(f"temporal prior for {name!r} events not fitted ({exc}); they are not scored",
                              TemporalPriorWarning, stacklevel=2)
                continue
            self.gmms_[name] = g
            self.background_[name] = q
            self.dims_[name] = dims
            self.observed_counts_[name] = np.isfinite(xi).sum(axis=0).tolist()
        return self

    def _gmm(self) -> TemporalGMM:
        return TemporalGMM(self.n_components_range, random_state=self.random_state, tol=self.tol,
                           max_iter=self.max_iter, n_init=self.n_init)

    def _fit_gmm(self, X: np.ndarray, fits: dict | None) -> TemporalGMM:
        """A GMM fitted on X, or the stored fit of equal vectors (``fits``)."""
        if fits is None:
            return self._gmm().fit(X)
        key = (tuple(self.n_components_range), self.random_state, self.tol, self.max_iter, self.n_init,
               X.shape, hashlib.blake2b(np.ascontiguousarray(X).tobytes(), digest_size=16).digest())
        hit = fits.get(key)
        if hit is not None and np.array_equal(hit[0], X, equal_nan=True):
            return hit[1]
        gmm = self._gmm().fit(X)
        fits[key] = (X.copy(), gmm)
        return gmm

    @property
    def paper_adaptation(self) -> Adaptation:
        """The paper's OA: the config's relevance and adapted parameters, q kept."""
        return Adaptation(self.config.relevance, tuple(self.config.adapt), False)

    def adapters(self, adaptation: Adaptation | None = None) -> dict[str, MapAdapter]:
        """A MAP adapter per scored event type, from the population prior (online
        adaptation with ``adaptation``; None: the paper's)."""
        a = adaptation or self.paper_adaptation
        return {name: MapAdapter(g, relevance=a.relevance, adapt=a.adapt) for name, g in self.gmms_.items()}

    def background_adapters(self, adaptation: Adaptation | None = None) -> dict[str, MapAdapter]:
        """A MAP adapter of each background GMM q_e when ``adaptation`` adapts the
        background (else none)."""
        a = adaptation or self.paper_adaptation
        if not a.background:
            return {}
        return {name: MapAdapter(q, relevance=a.relevance, adapt=a.adapt) for name, q in self.background_.items()}

    def intentional_lags(self, name: str, X: np.ndarray, target) -> np.ndarray:
        """The lag vectors an adapter of event type ``name`` learns from: of events
        with paired lags ``X`` (m, N, 3), those of the target slot ``target`` (one, or
        one per event), in the prior's dimensions; events with nothing observed left out."""
        return _lag_rows(X, target, self.dims_[name], intentional=True)[0]

    def accidental_lags(self, name: str, X: np.ndarray, target) -> np.ndarray:
        """What a background adapter learns from: the lag vectors of every other
        object than the target (slot ``target``, one or one per event), as
        :meth:`intentional_lags`."""
        return _lag_rows(X, target, self.dims_[name], intentional=False)[0]

    def event_loglik(self, name: str, X: np.ndarray, gmm: TemporalGMM | None = None,
                     background: TemporalGMM | None = None) -> np.ndarray:
        """log g/q for lag vectors X (..., 3); 0 where every entry is missing
        (``gmm``, ``background``: adapted g and q in place of the population's)."""
        g = gmm if gmm is not None else self.gmms_[name]
        q = background if background is not None else self.background_[name]
        flat = X.reshape(-1, 3)[:, self.dims_[name]]
        out = np.zeros(len(flat))
        seen = np.isfinite(flat).any(axis=1)
        if seen.any():
            out[seen] = g.score_samples(flat[seen]) - q.score_samples(flat[seen])
        return self.config.tp_weight * out.reshape(X.shape[:-1])

    def tp_evidence(self, part: ParticipantRequests, feat: TimingFeatures, adapt: bool = False,
                    history: list | None = None, adaptation: Adaptation | None = None) -> np.ndarray:
        """(n, N) temporal-prior evidence to add to the discrete evidence.

        With ``adapt``, the GMMs are MAP-adapted to this participant request by
        request, in the order performed, as ``adaptation`` says (None: the
        paper's; one with r = inf is BF+TP); ``history`` (optional list) receives
        the adapted intentional GMMs used for each request.
        """
        disc = np.zeros((len(part.t), part.n_objects))
        if not len(feat.request):
            return disc
        if adaptation is not None and not adaptation.adapts:
            adapt = False  # the candidate that keeps the population priors: BF+TP exactly
        if not adapt:
            for e, name in enumerate(EVENT_TYPES):
                if name not in self.gmms_:
                    continue
                sel = np.flatnonzero(feat.etype == e)
                if sel.size:
                    np.add.at(disc, feat.row[sel], self.event_loglik(name, feat.paired(self.delays_, sel)))
            return disc
        adapters = self.adapters(adaptation)
        background = self.background_adapters(adaptation)
        current = dict(self.gmms_)
        current_q = dict(self.background_)
        for r in range(len(part.target)):
            sel_r = feat.of_request(r)
            for e, name in enumerate(EVENT_TYPES):
                if name not in current:
                    continue
                sel = sel_r[feat.etype[sel_r] == e]
                if sel.size:
                    np.add.at(disc, feat.row[sel],
                              self.event_loglik(name, feat.paired(self.delays_, sel), current[name],
                                                current_q[name]))
            if history is not None:
                history.append(dict(current))
            # The request is resolved: its target is known, learn from its intentional lags.
            changed = False
            for e, name in enumerate(EVENT_TYPES):
                if name not in adapters:
                    continue
                sel = sel_r[feat.etype[sel_r] == e]
                if not sel.size:
                    continue
                X = feat.paired(self.delays_, sel)
                x = self.intentional_lags(name, X, part.target[r])
                if len(x):
                    adapters[name].accumulate(x)
                    changed = True
                if name in background:
                    xa = self.accidental_lags(name, X, part.target[r])
                    if len(xa):
                        background[name].accumulate(xa)
                        changed = True
            if changed:
                current = {name: adapters[name].adapted() for name in adapters}
                current_q.update({name: a.adapted() for name, a in background.items()})
        return disc

    # ----------------------------------------------------- choosing the adaptation

    def candidate_evidence(self, part: ParticipantRequests, feat: TimingFeatures,
                           candidates=ADAPTATION_CANDIDATES) -> np.ndarray:
        """(S, n, N): :meth:`tp_evidence` with ``adapt=True`` under each of the S
        ``candidates`` at once (equal to it to rounding, tested).

        The MAP statistics are taken against the population prior, so they do not
        depend on the candidate: one pass gathers them per request, their running
        sums give the statistics each request is scored with, and every candidate's
        adapted GMMs come from the same sums (adapted_parameters broadcasts over
        relevance factors and requests) and are scored together
        (stacked_log_density)."""
        candidates = tuple(candidates)
        S, R = len(candidates), len(part.target)
        disc = np.zeros((S, len(part.t), part.n_objects))
        if not len(feat.request):
            return disc
        relevance = np.array([c.relevance for c in candidates])
        for e, name in enumerate(EVENT_TYPES):
            if name not in self.gmms_:
                continue
            sel = np.flatnonzero(feat.etype == e)
            if not sel.size:
                continue
            X = feat.paired(self.delays_, sel)  # (m, N, 3)
            m, N = X.shape[:2]
            req = feat.request[sel]
            target = part.target[req]
            state = np.repeat(req, N)  # request r is scored with the statistics of requests < r
            flat = X.reshape(-1, 3)[:, self.dims_[name]]
            x, event = _lag_rows(X, target, self.dims_[name], intentional=True)
            g_stats = _running_statistics(self.gmms_[name], x, req[event], R)
            log_g = np.empty((S, len(flat)))
            for adapt in {c.adapt for c in candidates}:
                which = [i for i, c in enumerate(candidates) if c.adapt == adapt]
                params = _adapted_stack(self.gmms_[name], g_stats, relevance[which], adapt)
                log_g[which] = stacked_log_density(*params, flat, state)
            q = self.background_[name]
            log_q = np.broadcast_to(stacked_log_density(q.weights_[None, None], q.means_[None, None],
                                                        q.covariances_[None, None], flat), log_g.shape).copy()
            adapted_q = [i for i, c in enumerate(candidates) if c.background and c.adapts]
            if adapted_q:
                x, event = _lag_rows(X, target, self.dims_[name], intentional=False)
                q_stats = _running_statistics(q, x, req[event], R)
                for adapt in {candidates[i].adapt for i in adapted_q}:
                    which = [i for i in adapted_q if candidates[i].adapt == adapt]
                    params = _adapted_stack(q, q_stats, relevance[which], adapt)
                    log_q[which] = stacked_log_density(*params, flat, state)
            ll = self.config.tp_weight * (log_g - log_q).reshape(S, m, N)
            for s_ in range(S):
                np.add.at(disc[s_], feat.row[sel], ll[s_])
        return disc

    def adaptation_of(self, model: str) -> tuple[bool, Adaptation | None]:
        """How ``model`` scores with these priors, as ``(adapt, adaptation)`` for
        :meth:`tp_evidence` and the live scorer: BF+TP does not adapt, BF+TP+OA adapts
        the paper's way, BF+TP+OA* as :meth:`select_adaptation` chose (it must have run)."""
        if model in ("bf+tp", "bf+tp+sl"):  # BF+TP+SL: BF+TP's priors, plus spatial language
            return False, None
        if model == "bf+tp+oa":
            return True, None
        if model == "bf+tp+oa*":
            chosen = getattr(self, "adaptation_", None)
            if chosen is None:
                raise ValueError("BF+TP+OA* needs a TPModel whose adaptation was chosen (select_adaptation)")
            return True, chosen
        raise ValueError(f"{model!r} is not a temporal-prior model (bf+tp, bf+tp+oa, bf+tp+oa*, bf+tp+sl)")

    def evidence_of(self, model: str, part: ParticipantRequests, feat: TimingFeatures) -> np.ndarray:
        """(n, N) the discrete evidence ``model`` adds to BF's for ``part``: its
        temporal-prior evidence, adapted as :meth:`adaptation_of` says, and for a
        language model (BF+TP+SL) BF's spatial-language evidence too."""
        adapt, adaptation = self.adaptation_of(model)
        extra = self.tp_evidence(part, feat, adapt=adapt, adaptation=adaptation)
        if model in LANGUAGE_MODELS:
            extra = extra + self.bf_.language_evidence(part)
        return extra

    def select_adaptation(self, parts: list[ParticipantRequests], feats: list[TimingFeatures],
                          candidates=ADAPTATION_CANDIDATES) -> "TPModel":
        """BF+TP+OA*: choose the online adaptation among ``candidates`` by
        leave-one-participant-out over ``parts``, the participants this model was
        fitted on (never a held-out one): :func:`choose_adaptation` with this
        model's configuration and seed.  Sets ``adaptation_`` and
        ``adaptation_scores_`` ({label: mean first-attempt accuracy in %})."""
        self.adaptation_, self.adaptation_scores_ = choose_adaptation(
            parts, feats, self.config, candidates, random_state=self.random_state, tol=self.tol,
            max_iter=self.max_iter, n_init=self.n_init, n_components_range=self.n_components_range)
        return self


def inner_accuracies(parts: list[ParticipantRequests], feats: list[TimingFeatures], config: FilterConfig,
                     candidates=ADAPTATION_CANDIDATES, **tp_params) -> np.ndarray:
    """(participants, candidates): first-attempt accuracy (%, at ``config.threshold``)
    of each of ``parts`` held out in turn, the models (BF and the temporal priors)
    fitted on the others (``tp_params`` go to TPModel), replayed once per candidate
    adapted online as it says.  One TPModel fit per participant."""
    candidates = tuple(candidates)
    if not candidates:
        raise ValueError("choosing an adaptation needs at least one candidate")
    if len(parts) != len(feats) or len(parts) < 2:
        raise ValueError("choosing an adaptation needs one TimingFeatures per participant and two participants")
    S = len(candidates)
    accuracy = np.empty((len(parts), S))
    bf, timing = BFStatistics.of(parts, config), TimingStatistics.of(parts, feats)  # gathered once, as a fold's
    for j, (part, feat) in enumerate(zip(parts, feats)):
        tp = TPModel(config, **tp_params).fit_statistics(bf, timing, j)
        evidence = tp.candidate_evidence(part, feat, candidates)
        held, speech = tp.bf_.held_evidence(part), tp.bf_.speech_evidence(part)
        # every candidate's replay of the person in one batch: S copies of their requests
        batch = build_batch([part] * S, [held] * S, [speech + ev for ev in evidence], config)
        correct = replay(batch, config.threshold).first_correct.reshape(S, -1)
        accuracy[j] = 100.0 * correct.mean(axis=1)
    return accuracy


def pick_adaptation(accuracy: np.ndarray) -> int:
    """The candidate (column) to use given the inner accuracies (participants,
    candidates): the best mean, ties to the earlier column -- but the first column
    (no adaptation) unless the best beats it by more than one standard error of
    their paired difference across the participants (scipy.stats.sem), so that
    adaptation is switched on only where the training folds show more than noise."""
    accuracy = np.asarray(accuracy, dtype=float)
    mean = accuracy.mean(axis=0)
    best = int(np.argmax(mean))  # the first of the best
    if best == 0:
        return 0
    diff = accuracy[:, best] - accuracy[:, 0]
    margin = float(stats.sem(diff)) if len(diff) > 1 else 0.0
    return best if mean[best] - mean[0] > margin else 0


def choose_adaptation(parts: list[ParticipantRequests], feats: list[TimingFeatures], config: FilterConfig,
                      candidates=ADAPTATION_CANDIDATES, **tp_params) -> tuple[Adaptation, dict[str, float]]:
    """BF+TP+OA*'s adaptation for a fold whose training participants are ``parts``:
    :func:`pick_adaptation` of :func:`inner_accuracies`.  Returns the choice and
    {label: mean inner first-attempt accuracy in %}."""
    candidates = tuple(candidates)
    accuracy = inner_accuracies(parts, feats, config, candidates, **tp_params)
    scores = accuracy.mean(axis=0)
    return candidates[pick_adaptation(accuracy)], {c.label: float(v) for c, v in zip(candidates, scores)}


def _lag_rows(X: np.ndarray, target, dims: np.ndarray, intentional: bool) -> tuple[np.ndarray, np.ndarray]:
    """The target's (or every other object's) lag vectors of events X (m, N, 3), in
    the dimensions ``dims``, rows with nothing observed left out; and the event of
    each row."""
    pick = np.zeros(X.shape[:2], bool)
    pick[np.arange(len(X)), target] = True
    event, slot = np.nonzero(pick if intentional else ~pick)
    x = X[event, slot][:, dims]
    keep = np.isfinite(x).any(axis=1)
    return x[keep], event[keep]


def _running_statistics(prior: TemporalGMM, x: np.ndarray, req: np.ndarray, R: int) -> SufficientStatistics:
    """MapAdapter's statistics of the rows ``x`` (n, d) of requests ``req``, as running
    sums: entry r holds the rows of requests < r (R + 1 entries, the first empty)."""
    s = grouped_statistics(prior, x, req + 1, R + 1)
    cum = lambda a: np.cumsum(a, axis=0)  # noqa: E731
    return SufficientStatistics(cum(s.zeroth), cum(s.pair_counts), cum(s.pair_first), cum(s.second),
                                cum(s.n_samples))


def _adapted_stack(prior: TemporalGMM, stats: SufficientStatistics, relevance: np.ndarray, adapt):
    """(weights, means, covariances) stacked (S, R + 1, ...) for S relevance factors."""
    return adapted_parameters(prior.weights_, prior.means_, prior.covariances_, stats, relevance[:, None], adapt,
                              default_covariance_floor(prior))
