"""Live filter: one datapoint row at a time, for sensors streaming in.

``BeliefFilter.step(row)`` performs exactly the batched replay's step (the same
scaled forward recursion, evidence weighting and exactness fallback), so a
recording replayed row by row here and in :func:`fusion.filter.replay.replay`
gives the same beliefs (tested to 1e-9).  The belief is kept as probabilities and
the step is written for one scene's few objects: a handful of numpy calls a half
step (numpy's fixed cost per call, not the arithmetic, is what a 16-object step
pays).
"""
from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping

import numpy as np

from fusion.config import FilterConfig
from fusion.data.schema import MISSING_BOOL, SENSOR_COLUMNS, row_flag, row_value
from fusion.filter import bayes
from fusion.filter.bf_model import BFModel, spatial_evidence
from fusion.filter.calibration import Calibration
from fusion.filter.keywords import ATTRIBUTE_KINDS, KeywordClassifier
from fusion.filter.spatial_language import phrase_bins, phrase_table
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary

_NUMBERS = tuple(c for c, kind in SENSOR_COLUMNS if kind == "float")
_FLAGS = tuple(c for c, kind in SENSOR_COLUMNS if kind == "bool") + ("speaking",)
_FLAG_VALUES = {0.0, 1.0, float(MISSING_BOOL)}
_MAX = np.finfo(float).max


def _field(row: Mapping, column: str) -> float:
    try:
        return row_value(row.get(column))
    except ValueError:
        raise ValueError(f"BeliefFilter.step: {column} must be a number or empty, found {row.get(column)!r}") from None


def check_row(row: Mapping) -> float:
    """The ``t`` of a datapoints row the filter can fuse; a ValueError naming the
    column otherwise.  ``t`` must be a finite number; a sensor value a number, NaN
    or empty (not tracked), never infinite; a flag 0, 1, empty or MISSING_BOOL;
    ``speech_text`` text or empty.  Columns the row lacks are unobserved."""
    if row.get("t") is None or row.get("t") == "":
        raise ValueError("BeliefFilter.step: the row has no t (seconds since the request started)")
    t = _field(row, "t")
    if not math.isfinite(t):
        raise ValueError(f"BeliefFilter.step: t must be a finite number, found {row.get('t')!r}")
    for column in _NUMBERS:
        v = row.get(column)
        if math.isinf(v if v.__class__ is float else _field(row, column)):  # a float, as Table.row gives: fast
            raise ValueError(f"BeliefFilter.step: {column} must be finite (NaN or empty when not tracked), "
                             f"found {row.get(column)!r}")
    for column in _FLAGS:
        v = row.get(column)
        if v.__class__ is int and v in _FLAG_VALUES:  # as Table.row gives them: fast
            continue
        v = _field(row, column)
        if not (v in _FLAG_VALUES or math.isnan(v)):
            raise ValueError(f"BeliefFilter.step: {column} must be 0, 1 or empty, found {row.get(column)!r}")
    text = row.get("speech_text")
    if text is not None and not isinstance(text, str):
        raise ValueError(f"BeliefFilter.step: speech_text must be text, found {type(text).__name__} {text!r}")
    return t


class BeliefFilter:
    """Belief over one scene's objects, updated row by row.

    Parameters: ``objects`` (objects.csv rows of the scene, dicts), a fitted
    ``model`` (BFModel, or a TP model exposing ``live_scorer``), the person's
    fitted ``calibration``, and the ``config``.  ``temporal`` is an optional
    live temporal-prior scorer with ``observe(t, row, points) -> (N,) log-lik``.
    ``vocabulary`` classifies the words (the one the model's data were prepared with).
    With ``language`` the hypotheses' spatial phrases are scored too (BF+TP+SL:
    the model's ``language_``, fusion.filter.spatial_language), and its speech
    model reads the target's own words only (``own_unigram_``: a landmark's words,
    "next to the blue one", describe the landmark).
    """

    def __init__(self, objects, model: BFModel, calibration: Calibration, config: FilterConfig | None = None,
                 temporal=None, vocabulary: Vocabulary = DEFAULT_VOCABULARY, language: bool = False):
        self.objects = list(objects)
        self.model = model
        self.calibration = calibration
        self.config = config or model.config
        self.temporal = temporal
        self.vocabulary = vocabulary
        self.language = language

    def reset(self, previous_target: str | None = None) -> "BeliefFilter":
        """Start a new request (all objects candidates again); ``previous_target`` is
        the object handed over in the previous request, if any (what "the same as
        before" refers to)."""
        objs = self.objects
        if not objs:
            raise ValueError("BeliefFilter needs at least one object")
        self.object_ids_ = [o["object_id"] for o in objs]
        self.xy_ = np.array([[float(o["x"]), float(o["y"])] for o in objs])
        self.attributes_ = {k: np.array([o[k] for o in objs], dtype=object) for k in ATTRIBUTE_KINDS}
        self.classifier_ = KeywordClassifier.for_scene(*(self.attributes_[k] for k in ATTRIBUTE_KINDS),
                                                       vocabulary=self.vocabulary)
        # BF+TP+SL's speech model scores the target's own words (a landmark's left out)
        unigram = self.model.own_unigram_ if self.language else self.model.unigram_
        self.tables_ = {k: unigram.table(k, self.attributes_[k]) for k in ATTRIBUTE_KINDS}
        n = len(objs)
        self.active_ = np.ones(n, bool)
        self.rate_ = bayes.switch_rate(self.config.stay_prob, n, self.config.stay_period_s)
        self._p = np.exp(bayes.uniform(self.active_))
        self._t = None
        self._held = np.zeros(n)
        self._scored: Counter = Counter()
        self._text = None
        self.previous_target_ = previous_target if previous_target in self.object_ids_ else None
        self._phrases = phrase_table(self.vocabulary.spatial) if self.language else None
        self._said = np.zeros(n)
        if self.temporal is not None:
            self.temporal.reset()
        return self

    @property
    def belief(self) -> np.ndarray:
        return self._p.copy()

    @property
    def log_belief_(self) -> np.ndarray:
        """The belief's logarithm (-inf for an excluded object)."""
        return bayes.log(self._p)

    def _points(self, row: Mapping) -> dict[str, np.ndarray]:
        pts = {"head": self.calibration.point_of("head", row)}
        for hand in ("left", "right"):
            # a hand that is not pointing is a null gesture
            on = row_flag(row.get(f"{hand}_pointing"))
            pts[hand] = self.calibration.point_of(hand, row) if on else np.array([np.nan, np.nan])
        return pts

    def step(self, row: Mapping) -> np.ndarray:
        """Fuse one datapoint row (a mapping of datapoints.csv columns; empty or
        missing fields are unobserved) and return the belief (N,).  A row that
        :func:`check_row` refuses, or whose t is before the previous row's, raises
        ValueError and leaves the filter as it was."""
        t = check_row(row)
        if not hasattr(self, "_p"):
            self.reset()
        dt = 0.0 if self._t is None else t - self._t
        if dt < 0:
            raise ValueError(f"BeliefFilter.step: t={t} is before the previous row's t={self._t}; rows of a "
                             "request come in time order (reset() starts a new request)")
        # Sensor values far beyond any table (1e308) overflow: to an undefined point
        # (inf - inf, unobserved), or to one infinitely far, whose likelihood is 0
        # everywhere (which the update ignores); a t near 1e308 to an infinite weight.
        # Results, not faults, so without a warning; the belief stays finite.
        with np.errstate(over="ignore", invalid="ignore"):
            dt = min(dt, _MAX)
            # No time held, no evidence (also when the held evidence is -inf: -inf * 0 is NaN).
            w = min(dt / self.config.evidence_time_s, _MAX)
            cont = self._held * w if w > 0 else np.zeros_like(self._held)
            pts = self._points(row)
            fixation = np.array([row_flag(row.get("head_fixation"))])
            ll = spatial_evidence({m: p[None] for m, p in pts.items()}, fixation, self.xy_,
                                  self.model.precision_, self.config)[0]
        disc = self._speech(str(row.get("speech_text") or ""))
        if self.temporal is not None:
            disc = disc + self.temporal.observe(t, row, pts)
        self._p = self._advance(dt, cont, disc)
        self._held = ll
        self._t = t
        return self.belief

    def _advance(self, dt: float, cont: np.ndarray, disc: np.ndarray) -> np.ndarray:
        """predict(dt/2); update(cont); predict(dt/2); update(disc), as
        fusion.filter.replay does it for one request."""
        act = self.active_
        na = int(act.sum())
        beta = self.rate_ * na / max(na - 1, 1) if na > 1 else 0.0
        decay = math.exp(-beta * (0.5 * dt))
        jump = (1.0 - decay) / max(na, 1)
        p = self._p
        for ll in (cont, disc):
            p = p * decay  # in place from here: a few numpy calls on 16 numbers
            p += jump
            p *= act
            top = ll.max()  # the scaled likelihoods of the replay: the row's best at 1
            if top > -math.inf:
                lik = ll - top
                q = p * np.exp(lik, out=lik)
                s = q.sum()
            else:
                s = 0.0
            if s > 1e-300:
                q /= s
                p = q
            else:  # the scaled product vanished: the log-space update, as the replay
                p = np.exp(bayes.update(bayes.log(p), np.where(act, ll, -np.inf)))
        return p

    def _speech(self, text: str) -> np.ndarray:
        if text == self._text:
            return np.zeros(len(self.object_ids_))
        self._text = text
        now = self.classifier_.own_tokens(text) if self.language else self.classifier_.attribute_tokens(text)
        disc = self.model.word_loglik(self.tables_, self.attributes_, now - self._scored, self._scored - now,
                                      self.config.speech_weight, own=self.language)
        self._scored = now
        if self.language:  # the new hypothesis's relations minus the previous one's, as the batched replay
            prev = None if self.previous_target_ is None else self.object_ids_.index(self.previous_target_)
            said = phrase_bins(text, self._phrases, self.classifier_.lookup_table(), self.xy_, self.attributes_, prev)
            score = self.model.language_.evidence(said, len(self.object_ids_))
            disc = disc + (score - self._said)
            self._said = score
        return disc

    def exclude(self, object_id: str) -> np.ndarray:
        """Remove a wrongly guessed object: its belief stays 0 from now on."""
        i = self.object_ids_.index(object_id)
        self.active_[i] = False
        p = self._p * self.active_  # as the replay renormalises after a wrong guess
        self._p = p / p.sum() if p.sum() > 0 else p
        return self.belief

    def decision(self, threshold: float | None = None) -> tuple[str, float] | None:
        """(object_id, belief) if an object's belief has reached the threshold."""
        th = self.config.threshold if threshold is None else threshold
        b = self.belief
        i = int(np.argmax(b))
        return (self.object_ids_[i], float(b[i])) if b[i] >= th else None
