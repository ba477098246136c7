"""Hyperparameters of the fusion filter, as one frozen dataclass with documented defaults."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

# Every model, in the order tables list them: the paper's three, then BF+TP+OA*
# (the online adaptation chosen inside the training folds, docs/model.md).
# and BF+TP with spatial language (fusion.filter.spatial_language).
MODELS = ("bf", "bf+tp", "bf+tp+oa", "bf+tp+oa*", "bf+tp+sl")
# The models that add the spatial-language likelihood to their evidence.
LANGUAGE_MODELS = ("bf+tp+sl",)
# FilterConfig's parameters that only the language models read.
LANGUAGE_PARAMETERS = ("sl_prior_strength", "sl_prior_position_ratio", "sl_prior_rank_ratio", "sl_weight")
# The paper's models: the default wherever a list of models is optional.
PAPER_MODELS = MODELS[:3]
# The voluntary decision threshold of the paper; every default threshold is this one.
DEFAULT_THRESHOLD = 0.85


def check_threshold(value, where: str = "threshold") -> float:
    """A decision threshold as a float, checked: a number in (0, 1].  The one home of
    the threshold's range; ``where`` names it in the ValueError, e.g.
    ``"FilterConfig.threshold"``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{where} must be a number in (0, 1], got {value!r}") from None
    if not 0.0 < v <= 1.0:  # NaN fails too
        raise ValueError(f"{where} must be in (0, 1], got {value!r}")
    return v
# The parameters of a temporal-prior GMM that online adaptation may change.
ADAPTED_GMM_PARAMETERS = ("means", "weights", "covariances")


def check_models(models) -> tuple[str, ...]:
    """The model names in ``models`` (an iterable of names, or one name), checked
    and in the tables' order (MODELS).  Raises ValueError naming any unknown one,
    a name given twice, or an empty list."""
    models = (models,) if isinstance(models, str) else tuple(models)
    bad = [m for m in models if m not in MODELS]
    if bad or not models:
        raise ValueError(f"unknown model(s) {', '.join(map(repr, bad)) or '(none given)'}; "
                         f"choose from {', '.join(MODELS)}")
    twice = sorted({m for m in models if models.count(m) > 1})
    if twice:
        raise ValueError(f"model(s) {', '.join(map(repr, twice))} listed twice; give each once")
    return tuple(m for m in MODELS if m in models)


@dataclass(frozen=True)
class FilterConfig:
    """Parameters of the Bayes filter and its decisions.

    stay_prob:
        c of the paper: probability that the intended object stays the same over
        ``stay_period_s`` seconds, otherwise uniform over the other objects.  The
        transition is a continuous-time Markov chain so that any row spacing gives
        the same result (docs/model.md).
    stay_period_s:
        The time unit of ``stay_prob`` (1 s).
    evidence_time_s:
        Continuous evidence (head, hands) is a log-likelihood per ``evidence_time_s``
        of observation: a row holding for dt seconds contributes dt / evidence_time_s
        times its log-likelihood, so 60 Hz and event-sampled rows weigh alike.
    threshold:
        Voluntary decision when an object's belief reaches it (0.85, as the paper).
    unigram_smoothing:
        Additive (Laplace) smoothing of the unigram speech model.
    speech_weight:
        Exponent on the unigram likelihood of each attribute word (1 = plain Bayes).
    head_fixations_only:
        Use head rows only while the tracker reports a fixation (default: every
        observed head row, as the paper's p(h_t | x_t) at every step).
    min_sigma_m:
        Floor of the learned spatial standard deviations (metres).
    tp_window_s:
        A speech event is scored against the fixations and pointing whose onsets
        fall within ``tp_window_s`` before it and ``tp_after_s`` after it; the score
        is applied once the window has closed (causal, usable live).
    tp_after_s:
        See ``tp_window_s``.
    tp_weight:
        Exponent on the temporal-prior likelihood ratio (1 = plain Bayes).
    relevance:
        Relevance factor r of the MAP adaptation (Reynolds et al. 2000).
    adapt:
        GMM parameters adapted online: any of "means", "weights", "covariances".
    sl_prior_strength:
        Spatial language (BF+TP+SL): the prior meaning of a relation counts as
        this many training requests in which it was said (kappa, 4).
    sl_prior_position_ratio:
        The prior meaning's likelihood ratio between the two ends of the relation's
        axis (the far and the near third of the scene), 4.
    sl_prior_rank_ratio:
        The prior meaning's ratio between the most and the least along the axis
        among the objects the other words allow, 4.
    sl_weight:
        Exponent on the spatial-language likelihood ratio (1 = plain Bayes).
    """

    stay_prob: float = 0.98
    stay_period_s: float = 1.0
    evidence_time_s: float = 1.0
    threshold: float = DEFAULT_THRESHOLD
    unigram_smoothing: float = 1.0
    speech_weight: float = 1.0
    head_fixations_only: bool = False
    min_sigma_m: float = 0.01
    tp_window_s: float = 3.0
    tp_after_s: float = 1.0
    tp_weight: float = 1.0
    relevance: float = 16.0
    adapt: tuple[str, ...] = ("means",)
    sl_prior_strength: float = 4.0
    sl_prior_position_ratio: float = 4.0
    sl_prior_rank_ratio: float = 4.0
    sl_weight: float = 1.0

    def __post_init__(self):
        positive = ("stay_period_s", "evidence_time_s", "min_sigma_m", "tp_window_s", "relevance",
                    "sl_prior_strength", "sl_prior_position_ratio", "sl_prior_rank_ratio")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"FilterConfig.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("unigram_smoothing", "speech_weight", "tp_after_s", "tp_weight", "sl_weight"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"FilterConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if not 0.0 < self.stay_prob <= 1.0:
            raise ValueError(f"FilterConfig.stay_prob must be in (0, 1], got {self.stay_prob!r}")
        check_threshold(self.threshold, "FilterConfig.threshold")
        bad = set(self.adapt) - set(ADAPTED_GMM_PARAMETERS)
        if bad or "means" not in self.adapt:
            raise ValueError(
                f"FilterConfig.adapt must include 'means' and only 'means', 'weights', 'covariances'; got {self.adapt!r}"
            )


    def record(self, models) -> dict:
        """The parameters the results of ``models`` depend on, as JSON values
        (tuples as lists): every field, less LANGUAGE_PARAMETERS unless one of
        ``models`` is a language model (so the paper's models' records are as before)."""
        language = any(m in LANGUAGE_MODELS for m in check_models(models))
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()
                if language or k not in LANGUAGE_PARAMETERS}


@dataclass(frozen=True)
class Adaptation:
    """How the temporal priors follow the person being served (online adaptation).

    relevance:
        Reynolds' relevance factor r of the MAP adaptation (``math.inf``: none).
    adapt:
        The intentional-lag GMMs' parameters adapted, "means" first.
    background:
        Also MAP-adapt the accidental-lag (background) GMMs q_e, with the same
        relevance and parameters, to the other objects' lags of the person's
        resolved requests.

    The paper's OA is ``Adaptation(16.0, ("means",), False)`` (FilterConfig's
    relevance and adapt); BF+TP+OA* chooses one of ADAPTATION_CANDIDATES per fold.
    """

    relevance: float = 16.0
    adapt: tuple[str, ...] = ("means",)
    background: bool = False

    def __post_init__(self):
        if not self.relevance > 0:
            raise ValueError(f"Adaptation.relevance must be > 0 (inf: no adaptation), got {self.relevance!r}")
        bad = set(self.adapt) - set(ADAPTED_GMM_PARAMETERS)
        if bad or "means" not in self.adapt or len(set(self.adapt)) != len(self.adapt):
            raise ValueError(f"Adaptation.adapt must include 'means' and only {ADAPTED_GMM_PARAMETERS}, "
                             f"each once; got {self.adapt!r}")

    @property
    def adapts(self) -> bool:
        """False for the candidate that keeps the population priors (r = inf)."""
        return math.isfinite(self.relevance)

    @property
    def label(self) -> str:
        if not self.adapts:
            return "none"
        what = "+".join(self.adapt) + (", background" if self.background else "")
        return f"r={self.relevance:g} {what}"


NO_ADAPTATION = Adaptation(math.inf)

# BF+TP+OA*'s candidates, in the order that breaks ties (the first of the best
# wins): no adaptation, the paper's, then the relevance factors from the most to
# the least conservative, means before means and covariances, the background
# kept before adapted.  The grid was fixed on a design dataset (seed 1), not on
# the data it is reported on (docs/model.md).
ADAPTATION_RELEVANCES = (16.0, 8.0, 4.0, 2.0, 1.0)
ADAPTATION_CANDIDATES: tuple[Adaptation, ...] = (NO_ADAPTATION,) + tuple(
    Adaptation(r, adapt, background)
    for r in ADAPTATION_RELEVANCES
    for adapt in (("means",), ("means", "covariances"))
    for background in (False, True)
)
