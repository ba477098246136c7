"""The participant protocol (demo/participants/protocol.py) is an interface that code
outside this repository implements, so its names are pinned here to issue 13's text:
the attributes with their types, the methods with their parameter names and
annotations; and every participant of the project (the simulated people, the
replayed people, the tests' scripted person) takes the same parameter names, which
``isinstance`` on a runtime-checkable Protocol does not look at."""
from __future__ import annotations

import inspect
import typing

import pytest

from demo.participants.protocol import Participant, load_factory
from demo.participants.reactive import ReactivePerson
from demo.participants.replay import ReplayParticipant
from tests.demo.scripted_people import ScriptedPerson, UntimedPerson

# issue 13, section 1, written out
ATTRIBUTES = {"participant_id": str, "objects": list[dict], "calibration": list[dict]}
METHODS = {
    "start": ({"request_id": int, "target_id": str}, None),
    "next_row": ({}, dict | None),
    "show": ({"object_id": str, "start": float, "end": float}, None),
}


def _hints(func):
    hints = typing.get_type_hints(func)
    params = [p for p in inspect.signature(func).parameters.values() if p.name != "self"]
    return [p.name for p in params], {p.name: hints.get(p.name) for p in params}, hints.get("return")


def test_the_protocol_is_exactly_the_issues():
    assert typing.get_type_hints(Participant) == ATTRIBUTES
    members = {n for n, v in vars(Participant).items() if inspect.isfunction(v) and not n.startswith("_")}
    assert members == set(METHODS)
    for name, (params, ret) in METHODS.items():
        names, types, got_ret = _hints(getattr(Participant, name))
        assert names == list(params), name
        assert types == params, name
        assert got_ret == (type(None) if ret is None else ret), name


@pytest.mark.parametrize("cls", [ReactivePerson, ReplayParticipant, ScriptedPerson, UntimedPerson])
def test_the_projects_participants_take_the_protocols_parameter_names(cls):
    """A caller may pass the arguments by name (``show(object_id=..., start=..., end=...)``)."""
    for name, (params, _) in METHODS.items():
        names = [p for p in inspect.signature(getattr(cls, name)).parameters if p != "self"]
        assert names == list(params), f"{cls.__name__}.{name}{tuple(names)}"


def test_the_default_factories_are_module_level_make_participant_index_seed():
    for spec in ("demo.participants.reactive:make_participant", "demo.participants.replay:make_participant"):
        assert list(inspect.signature(load_factory(spec)).parameters) == ["index", "seed"], spec
