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
re-adapted from the population prior (Reynolds et al. 2000).  q_e is not adapted.
"""
from __future__ import annotations

import warnings

import numpy as np

from fusion.config import FilterConfig
from fusion.filter.bf_model import BFModel
from fusion.filter.prepare import ParticipantRequests
from fusion.temporal.features import EVENT_TYPES, TimingFeatures, pair_candidates, recognition_delay
from fusion.temporal.gmm import TemporalGMM
from fusion.temporal.map_adapt import MapAdapter

MAX_BACKGROUND_SAMPLES = 2000  # accidental vectors are plentiful; a fixed-seed subsample suffices
# Intentional vectors too, in a large study (the 30-participant default has < 1000 per
# type, so it is not subsampled): a fold's fit then costs the same however many
# participants train it.
MAX_INTENTIONAL_SAMPLES = 2000
# A lag dimension enters an event type's prior only if it is observed at least
# this often among both the intentional and the accidental training vectors;
# otherwise that modality is left out of the prior (marginalised) for that type.
MIN_DIM_OBSERVATIONS = 10


class TemporalPriorWarning(UserWarning):
    """An event type had too few training samples for a prior and is not scored."""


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


def learn_pairing_delays(parts, feats) -> np.ndarray:
    """Per event type, the offset at which a speech event is paired with an
    object's intervals (docs/model.md, "Pairing").  The onset is timed by voice
    activity: offset 0.  A word is timed when the recogniser shows it, later than
    it was spoken, and a quick next word's look can then be nearer: its offset
    starts at the recognition delay measured without labels (speech onset to the
    first recognised word) and moves to the mode of the target's head lags under
    the current pairing, a few times (training data only)."""
    delays = np.zeros(len(EVENT_TYPES))
    start = recognition_delay(parts)
    for e, name in enumerate(EVENT_TYPES):
        if name == "onset":
            continue
        # the target's head-lag candidates of every event of the type, all participants at once
        cand = []
        for p, f in zip(parts, feats):
            sel = np.flatnonzero(f.etype == e)
            if sel.size and f.C is not None:
                cand.append(f.C[sel, p.target[f.request[sel]], 0])
        cand = np.concatenate(cand) if cand else np.zeros((0, 1))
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


def training_samples(parts, feats, delays=None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Intentional and accidental lag vectors per event type from labelled requests."""
    out = {}
    for e, name in enumerate(EVENT_TYPES):
        inten, acc = [], []
        for p, f in zip(parts, feats):
            sel = np.flatnonzero(f.etype == e)
            if not sel.size:
                continue
            tgt = p.target[f.request[sel]]
            X = f.paired(delays, sel)  # (E, N, 3)
            inten.append(X[np.arange(len(sel)), tgt])
            mask = np.ones(X.shape[:2], bool)
            mask[np.arange(len(sel)), tgt] = False
            acc.append(X[mask])
        cat = lambda a: np.concatenate(a) if a else np.zeros((0, 3))  # noqa: E731
        xi, xa = cat(inten), cat(acc)
        xi = xi[np.isfinite(xi).any(axis=1)]
        xa = xa[np.isfinite(xa).any(axis=1)]
        out[name] = (xi, xa)
    return out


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
        self.bf_ = BFModel(self.config).fit(train)
        self.delays_ = learn_pairing_delays(train, feats)
        rng = np.random.default_rng(self.random_state)
        self.gmms_: dict[str, TemporalGMM] = {}
        self.background_: dict[str, TemporalGMM] = {}
        self.n_samples_: dict[str, tuple[int, int]] = {}
        self.dims_: dict[str, np.ndarray] = {}
        self.observed_counts_: dict[str, list[int]] = {}
        for name, (xi, xa) in training_samples(train, feats, self.delays_).items():
            self.n_samples_[name] = (len(xi), len(xa))
            dims = np.flatnonzero((np.isfinite(xi).sum(axis=0) >= MIN_DIM_OBSERVATIONS)
                                  & (np.isfinite(xa).sum(axis=0) >= MIN_DIM_OBSERVATIONS))
            if not dims.size:
                warnings.warn(f"temporal prior for {name!r} events not fitted (no modality observed "
                              f"{MIN_DIM_OBSERVATIONS} times); they are not scored", TemporalPriorWarning, stacklevel=2)
                continue
            xi, xa = xi[:, dims], xa[:, dims]
            xi = xi[np.isfinite(xi).any(axis=1)]
            xa = xa[np.isfinite(xa).any(axis=1)]
            if len(xa) > MAX_BACKGROUND_SAMPLES:
                xa = xa[np.sort(rng.choice(len(xa), MAX_BACKGROUND_SAMPLES, replace=False))]
            if len(xi) > MAX_INTENTIONAL_SAMPLES:
                xi = xi[np.sort(rng.choice(len(xi), MAX_INTENTIONAL_SAMPLES, replace=False))]
            try:
                g = self._gmm().fit(xi)
                q = self._gmm().fit(xa)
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

    def adapters(self) -> dict[str, MapAdapter]:
        """A MAP adapter per scored event type, from the population prior (online
        adaptation, with the config's relevance and adapted parameters)."""
        return {name: MapAdapter(g, relevance=self.config.relevance, adapt=self.config.adapt)
                for name, g in self.gmms_.items()}

    def intentional_lags(self, name: str, X: np.ndarray, target) -> np.ndarray:
        """The lag vectors an adapter of event type ``name`` learns from: of events
        with paired lags ``X`` (m, N, 3), those of the target slot ``target`` (one, or
        one per event), in the prior's dimensions; events with nothing observed left out."""
        x = X[np.arange(len(X)), target][:, self.dims_[name]]
        return x[np.isfinite(x).any(axis=1)]

    def event_loglik(self, name: str, X: np.ndarray, gmm: TemporalGMM | None = None) -> np.ndarray:
        """log g/q for lag vectors X (..., 3); 0 where every entry is missing."""
        g = gmm if gmm is not None else self.gmms_[name]
        q = self.background_[name]
        flat = X.reshape(-1, 3)[:, self.dims_[name]]
        out = np.zeros(len(flat))
        seen = np.isfinite(flat).any(axis=1)
        if seen.any():
            out[seen] = g.score_samples(flat[seen]) - q.score_samples(flat[seen])
        return self.config.tp_weight * out.reshape(X.shape[:-1])

    def tp_evidence(self, part: ParticipantRequests, feat: TimingFeatures, adapt: bool = False,
                    history: list | None = None) -> np.ndarray:
        """(n, N) temporal-prior evidence to add to the discrete evidence.

        With ``adapt``, the GMMs are MAP-adapted to this participant request by
        request, in the order performed; ``history`` (optional list) receives the
        adapted GMMs used for each request.
        """
        disc = np.zeros((len(part.t), part.n_objects))
        if not len(feat.request):
            return disc
        if not adapt:
            for e, name in enumerate(EVENT_TYPES):
                if name not in self.gmms_:
                    continue
                sel = np.flatnonzero(feat.etype == e)
                if sel.size:
                    np.add.at(disc, feat.row[sel], self.event_loglik(name, feat.paired(self.delays_, sel)))
            return disc
        adapters = self.adapters()
        current = dict(self.gmms_)
        for r in range(len(part.target)):
            sel_r = feat.of_request(r)
            for e, name in enumerate(EVENT_TYPES):
                if name not in current:
                    continue
                sel = sel_r[feat.etype[sel_r] == e]
                if sel.size:
                    np.add.at(disc, feat.row[sel],
                              self.event_loglik(name, feat.paired(self.delays_, sel), current[name]))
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
                x = self.intentional_lags(name, feat.paired(self.delays_, sel), part.target[r])
                if len(x):
                    adapters[name].accumulate(x)
                    changed = True
            if changed:
                current = {name: adapters[name].adapted() for name in adapters}
        return disc
