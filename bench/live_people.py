"""People for the live equivalence run (bench/live_equivalence.py): the simulated
reactive people of index 30 + I (p31, p32, ...), who are not among the default
data's 30 participants, so ``interact`` (fitted on all of the data) and ``live``
(fitted without the person's recordings) fit the same models."""
from __future__ import annotations

from demo.participants.reactive import ReactivePerson

OFFSET = 30


def make_participant(index: int, seed: int) -> ReactivePerson:
    return ReactivePerson(OFFSET + index, seed)
