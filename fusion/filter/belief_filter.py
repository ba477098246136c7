"""Live filter: one datapoint row at a time, for sensors streaming in.

``BeliefFilter.step(row)`` performs exactly the batched replay's step (same pure
functions, same evidence weighting), so a recording replayed row by row here and
in :func:`fusion.filter.replay.replay` gives the same beliefs (tested to 1e-9).
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Mapping

import numpy as np

from fusion.filter import bayes
from fusion.filter.calibration import Calibration
from fusion.config import FilterConfig
from fusion.filter.bf_model import BFModel, spatial_evidence
from fusion.filter.replay import step as filter_step
from fusion.filter.keywords import ATTRIBUTE_KINDS, KeywordClassifier
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary
from fusion.data.schema import row_flag


class BeliefFilter:
    """Belief over one scene's objects, updated row by row.

    Parameters: ``objects`` (objects.csv rows of the scene, dicts), a fitted
    ``model`` (BFModel, or a TP model exposing ``live_scorer``), the person's
    fitted ``calibration``, and the ``config``.  ``temporal`` is an optional
    live temporal-prior scorer with ``observe(t, row, points) -> (N,) log-lik``.
    ``vocabulary`` classifies the words (the one the model's data were prepared with).
    """

    def __init__(self, objects, model: BFModel, calibration: Calibration, config: FilterConfig | None = None,
                 temporal=None, vocabulary: Vocabulary = DEFAULT_VOCABULARY):
        self.objects = list(objects)
        self.model = model
        self.calibration = calibration
        self.config = config or model.config
        self.temporal = temporal
        self.vocabulary = vocabulary

    def reset(self) -> "BeliefFilter":
        """Start a new request (all objects candidates again)."""
        objs = self.objects
        if not objs:
            raise ValueError("BeliefFilter needs at least one object")
        self.object_ids_ = [o["object_id"] for o in objs]
        self.xy_ = np.array([[float(o["x"]), float(o["y"])] for o in objs])
        self.attributes_ = {k: np.array([o[k] for o in objs], dtype=object) for k in ATTRIBUTE_KINDS}
        self.classifier_ = KeywordClassifier.for_scene(*(self.attributes_[k] for k in ATTRIBUTE_KINDS),
                                                       vocabulary=self.vocabulary)
        self.tables_ = {k: self.model.unigram_.table(k, self.attributes_[k]) for k in ATTRIBUTE_KINDS}
        n = len(objs)
        self.active_ = np.ones(n, bool)
        self.log_belief_ = bayes.uniform(self.active_)
        self.rate_ = bayes.switch_rate(self.config.stay_prob, n, self.config.stay_period_s)
        self._t = None
        self._held = np.zeros(n)
        self._scored: Counter = Counter()
        self._text = None
        if self.temporal is not None:
            self.temporal.reset()
        return self

    @property
    def belief(self) -> np.ndarray:
        return np.exp(self.log_belief_)

    def _points(self, row: Mapping) -> dict[str, np.ndarray]:
        pts = {"head": self.calibration.point_of("head", row)}
        for hand in ("left", "right"):
            # a hand that is not pointing is a null gesture
            on = row_flag(row.get(f"{hand}_pointing"))
            pts[hand] = self.calibration.point_of(hand, row) if on else np.array([np.nan, np.nan])
        return pts

    def step(self, row: Mapping) -> np.ndarray:
        """Fuse one datapoint row (a mapping of datapoints.csv columns; empty or
        missing fields are unobserved) and return the belief (N,)."""
        if not hasattr(self, "log_belief_"):
            self.reset()
        t = float(row["t"])
        dt = 0.0 if self._t is None else t - self._t
        if dt < 0:
            raise ValueError(f"BeliefFilter.step: t={t} is before the previous row's t={self._t}")
        cont = self._held * (dt / self.config.evidence_time_s)
        pts = self._points(row)
        fixation = np.array([row_flag(row.get("head_fixation"))])
        ll = spatial_evidence({m: p[None] for m, p in pts.items()}, fixation, self.xy_, self.model.precision_,
                              self.config)[0]
        disc = self._speech(str(row.get("speech_text") or ""))
        if self.temporal is not None:
            disc = disc + self.temporal.observe(t, row, pts)
        self.log_belief_ = filter_step(self.log_belief_, dt, cont, disc, self.rate_, self.active_)
        self._held = ll
        self._t = t
        return self.belief

    def _speech(self, text: str) -> np.ndarray:
        if text == self._text:
            return np.zeros(len(self.object_ids_))
        self._text = text
        now = self.classifier_.attribute_tokens(text)
        disc = self.model.word_loglik(self.tables_, self.attributes_, now - self._scored, self._scored - now,
                                      self.config.speech_weight)
        self._scored = now
        return disc

    def exclude(self, object_id: str) -> np.ndarray:
        """Remove a wrongly guessed object: its belief stays 0 from now on."""
        i = self.object_ids_.index(object_id)
        self.active_[i] = False
        self.log_belief_ = bayes.exclude(self.log_belief_, i)
        return self.belief

    def decision(self, threshold: float | None = None) -> tuple[str, float] | None:
        """(object_id, belief) if an object's belief has reached the threshold."""
        th = self.config.threshold if threshold is None else threshold
        b = self.belief
        i = int(np.argmax(b))
        return (self.object_ids_[i], float(b[i])) if b[i] >= th else None
