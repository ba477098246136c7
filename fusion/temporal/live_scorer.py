"""The temporal prior for the live filter (``BeliefFilter(temporal=...)``).

Computes, row by row, the same events and lag vectors as
:func:`fusion.temporal.features.timing_features` and scores them with a fitted
:class:`fusion.temporal.tp_model.TPModel`; with ``adapt=True`` the GMMs are
MAP-adapted after each resolved request (call :meth:`resolve`), as ``adaptation``
says (None: the paper's OA; BF+TP+OA* passes the model's chosen ``adaptation_``).
Speech words are classified with ``vocabulary``, as the model's data were.
"""
from __future__ import annotations

from collections import Counter

import numpy as np

from fusion.data.schema import row_flag
from fusion.filter.keywords import ATTRIBUTE_KINDS, KeywordClassifier
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary
from fusion.temporal.features import EVENT_TYPES, LiveTimingTracker


class LiveTemporalScorer:
    def __init__(self, model, objects, adapt: bool = False, adaptation=None,
                 vocabulary: Vocabulary = DEFAULT_VOCABULARY):
        self.model = model
        self.objects = list(objects)
        # an adaptation with r = inf keeps the population priors (BF+TP), as tp_evidence
        self.adapt = adapt and (adaptation is None or adaptation.adapts)
        self.adaptation = adaptation
        xy = np.array([[float(o["x"]), float(o["y"])] for o in self.objects])
        cfg = model.config
        self.tracker = LiveTimingTracker(xy, cfg.tp_window_s, cfg.tp_after_s, delays=model.delays_)
        attrs = {k: [o[k] for o in self.objects] for k in ATTRIBUTE_KINDS}
        self.classifier = KeywordClassifier.for_scene(*(attrs[k] for k in ATTRIBUTE_KINDS), vocabulary=vocabulary)
        self.current = dict(model.gmms_)
        self.current_q = dict(model.background_)
        self.adapters = None
        self.background_adapters = {}
        if self.adapt:
            self.adapters = model.adapters(adaptation)
            self.background_adapters = model.background_adapters(adaptation)
        self.reset()

    def reset(self):
        self.tracker.reset()
        self._text = None
        self._scored: Counter = Counter()
        self._deictic_seen = 0
        self._events: list[tuple[str, np.ndarray]] = []

    def observe(self, t: float, row, points: dict) -> np.ndarray:
        text = str(row.get("speech_text") or "")
        new_attr = False
        if text != self._text:
            self._text = text
            now = self.classifier.attribute_tokens(text)
            new_attr = sum((now - self._scored).values()) > 0
            self._scored = now
        n = self.classifier.deictic_count(text)
        new_deictic = n > self._deictic_seen
        self._deictic_seen = max(self._deictic_seen, n)
        head_ok = np.isfinite(points["head"]).all()
        flags = {
            "head": row_flag(row.get("head_fixation")) and head_ok,
            "left": bool(np.isfinite(points["left"]).all()),
            "right": bool(np.isfinite(points["right"]).all()),
        }
        ready = self.tracker.observe(t, flags, points, row_flag(row.get("speaking")), new_deictic, new_attr)
        ll = np.zeros(len(self.objects))
        for etype, X in ready:
            name = EVENT_TYPES[etype]
            self._events.append((name, X))
            if name in self.current:
                ll += self.model.event_loglik(name, X[None], self.current[name], self.current_q[name])[0]
        return ll

    def resolve(self, target_id: str) -> None:
        """The request is resolved: learn (if adapting) from its intentional lags."""
        if self.adapters is not None:
            slot = [o["object_id"] for o in self.objects].index(target_id)
            changed = False
            for name, X in self._events:
                if name not in self.adapters:
                    continue
                x = self.model.intentional_lags(name, X[None], slot)
                if len(x):
                    self.adapters[name].accumulate(x)
                    changed = True
                if name in self.background_adapters:
                    xa = self.model.accidental_lags(name, X[None], slot)
                    if len(xa):
                        self.background_adapters[name].accumulate(xa)
                        changed = True
            if changed:
                self.current = {n: a.adapted() for n, a in self.adapters.items()}
                self.current_q.update({n: a.adapted() for n, a in self.background_adapters.items()})
        self._events = []
