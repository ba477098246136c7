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

from fusion.filter.calibration import Calibration, CalibrationConfig, CalibrationFallbackWarning
from fusion.data import Dataset
from fusion.filter.keywords import ATTRIBUTE_KINDS, KeywordClassifier, hypothesis_changes
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary


@dataclass
class ParticipantRequests:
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
    added: list  # per row Counter of attribute tokens (kind, value) newly recognised
    removed: list  # per row Counter of attribute tokens retracted by a revision
    deictic_new: np.ndarray  # (n,) number of deictic words newly recognised at the row
    final_tokens: list  # per request Counter of attribute tokens of the last hypothesis
    speech_text: np.ndarray  # (n,) str
    calibration_fallback: dict[str, bool]

    @property
    def n_objects(self) -> int:
        return len(self.object_ids)

    def target_attributes(self, r: int) -> dict[str, str]:
        s = self.target[r]
        return {k: self.attributes[k][s] for k in ATTRIBUTE_KINDS}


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
    texts = np.asarray(rows["speech_text"], dtype=object)
    added, removed, final_tokens = [], [], []
    deictic_new = np.zeros(len(t), dtype=np.int64)
    for r in range(len(lengths)):
        a, b = offsets[r], offsets[r + 1]
        ad, rm = hypothesis_changes(texts[a:b], classifier)
        added += ad
        removed += rm
        final_tokens.append(classifier.attribute_tokens(texts[b - 1]) if b > a else Counter())
        seen = 0
        for k in range(a, b):
            n = classifier.deictic_count(texts[k])
            deictic_new[k] = max(0, n - seen)
            seen = max(seen, n)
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
        added=added,
        removed=removed,
        deictic_new=deictic_new,
        final_tokens=final_tokens,
        speech_text=texts,
        calibration_fallback=dict(calib.fallback_),
    )
