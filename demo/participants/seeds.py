"""The simulated study's seeding: every participant, request and phase draws from its
own child of the study seed (``numpy.random.SeedSequence``), numbered as ``spawn``
would number it, so that what a person does never depends on what was drawn for
another person, request or phase, nor on the order they are made in."""
from __future__ import annotations

import numpy as np

PHASE_STREAMS = ("speech", "recogniser", "intent", "head", "hands")  # a phase's random streams
# children of a participant's seed (the order simulate has always used) and of a request's
PERSON_STREAM, SCENE_STREAM, TARGETS_STREAM, CALIBRATION_STREAM, FIRST_REQUEST_STREAM = 0, 1, 2, 3, 5
REQUEST_LEVEL_STREAM, TRACKING_STREAM, WIZARD_STREAM, NOISE_STREAM, NULL_STREAM, FIRST_PHASE_STREAM = 0, 1, 2, 3, 4, 10


def participant_id(index: int) -> str:
    return f"p{index + 1:02d}"


def child_seed(seq: np.random.SeedSequence, *key: int) -> np.random.SeedSequence:
    """The child ``key`` of ``seq``, as ``seq.spawn`` would number it, without spawning."""
    return np.random.SeedSequence(seq.entropy, spawn_key=tuple(seq.spawn_key) + tuple(key))


def participant_seed(seed: int, index: int) -> np.random.SeedSequence:
    """Participant ``index``'s seed: ``SeedSequence(seed).spawn(n)[index]`` for any n."""
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if not isinstance(index, (int, np.integer)) or index < 0:
        raise ValueError(f"participant index must be a non-negative integer (0 is p01), got {index!r}")
    return np.random.SeedSequence(int(seed), spawn_key=(int(index),))


def request_seed(seed: int, index: int, request_id: int) -> np.random.SeedSequence:
    return child_seed(participant_seed(seed, index), FIRST_REQUEST_STREAM + int(request_id))


def target_order(rng: np.random.Generator, ids: list[str], n: int) -> list[str]:
    """Targets in performed order: shuffled passes over the scene, never the
    same block twice in a row."""
    out: list[str] = []
    while len(out) < n:
        perm = [ids[i] for i in rng.permutation(len(ids))]
        if out and perm[0] == out[-1]:
            perm[0], perm[1] = perm[1], perm[0]
        out += perm
    return out[:n]


def study_targets(object_ids, n: int, seed: int, index: int) -> list[str]:
    """The first ``n`` targets the simulated study (seed ``seed``) asks participant
    ``index`` for, at a table of ``object_ids`` (in objects.csv order):
    :func:`target_order` drawn from that participant's targets stream.  Needs only
    the table, so it serves any participant (``simulate --person-model``)."""
    rng = np.random.default_rng(child_seed(participant_seed(seed, index), TARGETS_STREAM))
    return target_order(rng, list(object_ids), n)


class PhaseStreams(dict):
    """A phase's random generators (PHASE_STREAMS), each made on first use."""

    def __init__(self, seq: np.random.SeedSequence):
        super().__init__()
        self.seq = seq

    def __missing__(self, name: str) -> np.random.Generator:
        rng = self[name] = np.random.default_rng(child_seed(self.seq, PHASE_STREAMS.index(name)))
        return rng
