"""The first decision in one recorded request, from either source ``mrfetch render``
offers: the fusion filter or the recording's wizard.

The filter learns everything leave-one-participant-out, as in the evaluation: the
request's participant is held out, the models are fitted on the others, and the
participant's requests are replayed in the order performed (online adaptation
depends on it).  The wizard's decision is read from the recording."""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from fusion.config import FilterConfig
from fusion.data import Dataset
from fusion.evaluation.folds import fold_batches, prepare
from fusion.filter.replay import replay
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary


@dataclass(frozen=True)
class FirstDecision:
    """The first decision in a request: at row ``row`` (index within the request's
    rows) ``guess_id`` is guessed; ``beliefs`` maps object ids to probabilities at
    that row (empty when the source has none), ``source`` says who decided,
    ``belief`` is the guess's probability (NaN without beliefs) and ``voluntary``
    False for a decision the filter was forced to at the request's end."""

    row: int
    guess_id: str
    beliefs: dict = field(default_factory=dict)
    source: str = ""
    belief: float = math.nan
    voluntary: bool = True


def filter_first_decision(dataset: Dataset, k: int, threshold: float | None = None, *, model: str = "bf+tp+oa",
                          config: FilterConfig = FilterConfig(), prepared=None,
                          vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> FirstDecision:
    """The fusion filter's first attempt at request ``k`` (index into dataset.requests),
    deciding at ``threshold`` (default: the config's); words classified with
    ``vocabulary`` (when ``prepared`` is not given)."""
    if threshold is not None:
        config = replace(config, threshold=threshold)
    pid = dataset.requests.participant_id[k]
    rid = int(dataset.requests.request_id[k])
    prep = prepared if prepared is not None else prepare(dataset, config, vocabulary=vocabulary)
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
    voluntary = bool(res.attempts["voluntary"][j])
    return FirstDecision(row, str(ids[slot]),
                         {str(ids[i]): float(probs[i]) for i in range(len(ids)) if batch.active[r, i]},
                         f"filter ({model}, {'voluntary' if voluntary else 'forced'})",
                         float(res.attempts["belief"][j]), voluntary)


def wizard_first_decision(dataset: Dataset, k: int, threshold: float | None = None) -> FirstDecision:
    """The wizard's first guess in request ``k``: the first row where the recording's
    ``wizard_guess_id`` becomes non-empty or changes (no beliefs; the wizard decided
    without a threshold, so ``threshold`` is not used)."""
    guesses = dataset.request_rows(k)["wizard_guess_id"]
    for i, g in enumerate(guesses):
        if g and (i == 0 or g != guesses[i - 1]):
            return FirstDecision(i, str(g), source="wizard")
    pid, rid = dataset.requests.participant_id[k], int(dataset.requests.request_id[k])
    raise ValueError(f"request {rid} of participant {pid} has no wizard guess to render")
