"""Live filter: one datapoint row at a time, for sensors streaming in.

``BeliefFilter.step(row)`` checks the row with the reader's
:func:`fusion.data.reader.parse_row` and runs the batched replay's step
(:func:`fusion.filter.bayes.step`) on it, so a recording replayed row by row here
and in :func:`fusion.filter.replay.replay` gives the same beliefs (tested to 1e-9).
:meth:`BeliefFilter.decision` and :meth:`BeliefFilter.exclude` are the decision
rule of :mod:`fusion.filter.decision`.
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Mapping

import numpy as np

from fusion.config import FilterConfig
from fusion.data.reader import RowError, parse_row
from fusion.data.schema import SENSOR_COLUMNS
from fusion.filter import bayes, decision
from fusion.filter.bf_model import BFModel, spatial_evidence
from fusion.filter.calibration import Calibration
from fusion.filter.keywords import ATTRIBUTE_KINDS, KeywordClassifier
from fusion.filter.spatial_language import phrase_bins, phrase_table
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary

_MAX = np.finfo(float).max
# What a row may leave out: the filter needs no ids, and a sensor the row lacks is
# unobserved (None: an empty field, as parse_row reads it).
_UNOBSERVED = {"participant_id": "live", "request_id": 0, "speech_text": None,
               **{column: None for column, _ in SENSOR_COLUMNS}, "speaking": None}


def _parsed(row: Mapping) -> dict:
    """A datapoints row the filter can fuse, checked and converted by the reader's
    :func:`fusion.data.reader.parse_row` (a live row: no target needed), with the
    columns it lacks unobserved; ``t`` is required.  ValueError naming the column
    otherwise."""
    try:
        return parse_row({**_UNOBSERVED, **row}, "datapoints", live=True)
    except RowError as e:
        raise ValueError(f"BeliefFilter.step: {e}") from None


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

    Use, per request::

        filt.reset(previous_target)
        for row in rows:
            belief = filt.step(row)
            guess = filt.decision(threshold)  # (object_id, belief) or None
            ...                               # a wrong guess: filt.exclude(object_id)
        last = filt.forced()                  # the forced guess, if the request ends unresolved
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
        self._p = bayes.uniform(self.active_)
        self._chain()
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
            on = row[f"{hand}_pointing"] == 1
            pts[hand] = self.calibration.point_of(hand, row) if on else np.array([np.nan, np.nan])
        return pts

    def step(self, row: Mapping) -> np.ndarray:
        """Fuse one datapoint row (a mapping of datapoints.csv columns; empty or
        missing fields are unobserved) and return the belief (N,).  A row that
        the reader's :func:`~fusion.data.reader.parse_row` refuses (a live row:
        no target needed; ``t`` is required, other columns it lacks are
        unobserved), or whose t is before the previous row's, raises ValueError
        naming the column and leaves the filter as it was."""
        row = _parsed(row)
        t = row["t"]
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
            fixation = np.array([row["head_fixation"] == 1])
            ll = spatial_evidence({m: p[None] for m, p in pts.items()}, fixation, self.xy_,
                                  self.model.precision_, self.config)[0]
        disc = self._speech(row["speech_text"])
        if self.temporal is not None:
            disc = disc + self.temporal.observe(t, row, pts)
        self._p = self._advance(dt, cont, disc)
        self._held = ll
        self._t = t
        return self.belief

    def _advance(self, dt: float, cont: np.ndarray, disc: np.ndarray) -> np.ndarray:
        """The batched replay's step (fusion.filter.bayes.step) on this one row."""
        decay, jump = bayes.chain(self._beta, self._na, 0.5 * dt)
        return bayes.step(self._p, decay, jump, self.active_, cont, bayes.scaled(cont), disc, bayes.scaled(disc))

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
        """Remove a wrongly guessed object: its belief stays 0 from now on
        (fusion.filter.decision.exclude)."""
        self._p, self.active_ = decision.exclude(self._p, self.active_, self.object_ids_.index(object_id))
        self._chain()
        return self.belief

    def _chain(self) -> None:
        """The chain's candidates and decay rate, which change only when one is excluded."""
        self._na = int(self.active_.sum())
        self._beta = float(bayes.decay_rate(self.rate_, self._na))

    def decision(self, threshold: float | None = None) -> tuple[str, float] | None:
        """(object_id, belief) if the robot commits now (fusion.filter.decision.commit:
        the most believed object, once its belief has reached the threshold)."""
        slot, belief, voluntary = decision.commit(self._p, self.config.threshold if threshold is None else threshold)
        return (self.object_ids_[slot], float(belief)) if voluntary else None

    def forced(self) -> tuple[str, float] | None:
        """(object_id, belief) of the forced guess at a request's end
        (fusion.filter.decision.force: the most believed object still a
        candidate); None when every object has been excluded."""
        slot, belief, possible = decision.force(self._p, self.active_)
        return (self.object_ids_[slot], float(belief)) if possible else None
