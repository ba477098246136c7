"""The filter's first decision in one recorded request (for ``mrfetch render``).

Everything is learned leave-one-participant-out, as in the evaluation: the
request's participant is held out, the models are fitted on the others, and
the participant's requests are replayed in the order performed (online
adaptation depends on it)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fusion.config import FilterConfig
from fusion.data import Dataset
from fusion.evaluation.folds import fold_batches, prepare
from fusion.filter.replay import replay


@dataclass(frozen=True)
class FirstDecision:
    row: int  # index within the request's rows
    guess_id: str
    belief: float
    voluntary: bool
    beliefs: dict  # object id -> probability at that row


def first_decision(dataset: Dataset, k: int, model: str = "bf+tp+oa", config: FilterConfig = FilterConfig(),
                   prepared=None) -> FirstDecision:
    """First attempt of request ``k`` (index into dataset.requests)."""
    pid = dataset.requests.participant_id[k]
    rid = int(dataset.requests.request_id[k])
    prep = prepared if prepared is not None else prepare(dataset, config)
    held = prep.participants.index(pid)
    batch = fold_batches(prep, held, (model,), config)[model]
    res, beliefs = replay(batch, config.threshold, record_beliefs=True)
    r = int(np.flatnonzero(batch.request_id == rid)[0])
    sel = np.flatnonzero(res.attempts["request"] == r)
    j = sel[0]
    a, b = batch.offsets[r], batch.offsets[r + 1]
    row = int(np.searchsorted(batch.t[a:b], res.attempts["t"][j], side="left"))
    slot = int(res.attempts["slot"][j])
    ids = batch.object_ids[r]
    probs = beliefs[a + row]
    return FirstDecision(row, str(ids[slot]), float(res.attempts["belief"][j]), bool(res.attempts["voluntary"][j]),
                         {str(ids[i]): float(probs[i]) for i in range(len(ids)) if batch.active[r, i]})
