"""A participant who replays a recording: the rows of a dataset's requests, as
they were recorded, whatever the robot shows (``show`` is noted and ignored).

This is the paper's protocol seen through the participant protocol
(:mod:`demo.participants.protocol`): with it, the live loop's first decisions are
the replayed evaluation's (tests/demo/test_interact.py), and it lets recorded
people, who reacted to the wizard and not to the robot, be run by ``mrfetch
interact --person-model demo.participants.replay:make_participant``.
"""
from __future__ import annotations

from functools import lru_cache

from demo.default_data import default_dataset
from fusion.data.reader import read_dataset


class ReplayParticipant:
    """Participant ``participant_id`` of ``dataset`` (a fusion.data.Dataset), replayed.

    ``targets(n)`` are the recorded targets in the order performed; ``start(r,
    target)`` begins the recorded request r (ValueError if the recording asked
    for another block); ``next_row`` gives its rows as recorded, then None;
    ``show`` is recorded in ``shows`` and changes nothing in the rows.  Since the
    recorded speech answers the wizard's guesses, not the robot's, the person answers
    the robot's previews with the protocol's explicit ``answer()``, as with a button:
    "yes" for the recorded target, "no" otherwise, as soon as the preview is shown
    (the loop hears it at the commit's row: a wrong guess is excluded where the
    evaluation's replay excludes it, fusion/filter/replay.py).
    """

    def __init__(self, dataset, participant_id: str):
        if participant_id not in dataset.participants:
            raise ValueError(f"no participant {participant_id!r} in the dataset; participants: "
                             f"{', '.join(dataset.participants)}")
        self.dataset = dataset
        self.participant_id = participant_id
        tab = dataset.objects_of(participant_id)
        self.objects = [tab.row(i) for i in range(len(tab))]
        cal = dataset.calibration_of(participant_id)
        self.calibration = [] if cal is None else [cal.row(i) for i in range(len(cal))]
        self._requests = {int(dataset.requests.request_id[k]): int(k)
                          for k in dataset.requests.of_participant(participant_id)}
        self.shows: list[tuple[str, float, float]] = []
        self._rows = None
        self._next = 0

    def _recorded_target(self, request_id: int) -> str:
        return str(self.dataset.request_rows(self._requests[request_id])["target_id"][0])

    def targets(self, n: int) -> list[str]:
        ids = sorted(self._requests)[:n]
        return [self._recorded_target(r) for r in ids]

    def start(self, request_id: int, target_id: str) -> None:
        request_id = int(request_id)
        if request_id not in self._requests:
            raise ValueError(f"{self.participant_id} has no recorded request {request_id}; recorded: "
                             f"{sorted(self._requests)}")
        recorded = self._recorded_target(request_id)
        if target_id != recorded:
            raise ValueError(f"{self.participant_id}'s recorded request {request_id} asked for {recorded!r}, "
                             f"not {target_id!r}")
        self._rows = self.dataset.request_rows(self._requests[request_id])
        self._target = recorded
        self._next = 0
        self.shows = []

    def next_row(self) -> dict | None:
        if self._rows is None:
            raise RuntimeError("start() a request first")
        if self._next >= len(self._rows):
            return None
        row = self._rows.row(self._next)
        self._next += 1
        return row

    def show(self, object_id: str, start: float, end: float) -> None:
        self.shows.append((object_id, float(start), float(end)))

    def answer(self) -> str | None:
        """The explicit answer to the last preview (None before one is shown)."""
        if not self.shows:
            return None
        return "yes" if self.shows[-1][0] == self._target else "no"


@lru_cache(maxsize=2)
def _default_recordings(seed: int):
    # read once per process: a factory is called once per person and model
    return read_dataset(default_dataset("event", seed=seed))


def make_participant(index: int, seed: int) -> ReplayParticipant:
    """Participant ``index`` (0-based) of the default simulated dataset of ``seed``
    (``mrfetch simulate --seed SEED``'s recordings), replayed."""
    dataset = _default_recordings(int(seed))
    pids = dataset.participants
    if not 0 <= index < len(pids):
        raise ValueError(f"the default dataset has participants 0..{len(pids) - 1}, not {index}")
    return ReplayParticipant(dataset, pids[index])
