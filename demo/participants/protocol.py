"""The participant protocol: anything that behaves like a person at the table.

The project's simulated people, a scripted person in a test and, later, a live
headset implement :class:`Participant`; code outside this repository implements
it too, so its names and semantics are an interface and do not change.  People
are made by a factory, a module-level function ``make_participant(index: int,
seed: int) -> Participant``, named on the command line as ``MODULE:FUNCTION``
(``--person-model``) and loaded with :func:`load_factory`.

Optional, beside the three methods: ``answer() -> str | None``, an explicit answer
("yes" or "no") to the preview shown last, where the participant gives one (a
button, an operator: ``feedback`` in ``mrfetch-live/1``); None while there is none.
Where it is absent or None the robot hears the answer in the person's speech.
"""
from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Protocol, runtime_checkable


@runtime_checkable
class Participant(Protocol):
    participant_id: str
    objects: list[dict]  # the table: objects.csv rows (object_id, x, y, z, colour, shape, size[, yaw])
    calibration: list[dict]  # this person's calibration.csv rows; may be empty (geometric fallback)

    def start(self, request_id: int, target_id: str) -> None:
        """A new request: ``target_id`` is the block the person wants; request time restarts at 0."""
        ...

    def next_row(self) -> dict | None:
        """The next datapoints.csv row of this request, in time order (column names as in
        the spec, values as csv.DictReader gives them or numbers; '' or NaN is a tracking
        loss); None once the person is done with the request: they confirmed a right
        preview, or gave up."""
        ...

    def show(self, object_id: str, start: float, end: float) -> None:
        """The robot previews its pick of ``object_id`` over [start, end] (request time, s);
        ``start`` >= the t of every row returned so far.  (mrfetch's loop reads a
        ValueError raised here as the person refusing the preview, e.g. after the end of
        the request; any other exception stops the run naming the participant.)"""
        ...


Factory = Callable[[int, int], Participant]


def load_factory(spec: str) -> Factory:
    """The factory named by ``MODULE:FUNCTION`` (imported from the Python path).
    ValueError with what to fix when the module or the function is missing."""
    module_name, sep, func_name = spec.partition(":")
    if not sep or not module_name or not func_name:
        raise ValueError(f"--person-model must look like MODULE:FUNCTION, got {spec!r}")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"--person-model {spec}: cannot import {module_name!r} ({exc}); "
                         "is it on the Python path (PYTHONPATH)?") from None
    factory = getattr(module, func_name, None)
    if not callable(factory):
        raise ValueError(f"--person-model {spec}: {module_name} has no function {func_name!r}")
    return factory
