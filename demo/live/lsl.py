"""The Lab Streaming Layer side of ``mrfetch-live/1``: stream descriptions, outlets,
finding a participant's streams and opening inlets on them (pylsl, extra ``live``).

A stream's ``desc`` holds ``participant`` (the participant_id that keeps two
people on one machine apart), ``channels/channel/label`` per channel (the LSL
convention) and, for the session stream, ``scene`` and ``calibration`` (JSON).
"""
from __future__ import annotations

import json
import re
import time

import pylsl
from pylsl.util import LostError

from fusion.data.live_streams import CHANNELS, LIVE_SCHEMA, PERSON_STREAMS, ROBOT, SENSOR_STREAMS

_ID_RE = re.compile(r"[A-Za-z0-9_.\-]+")
CONNECT_TIMEOUT_S = 5.0


def check_participant_id(pid: str) -> str:
    """A participant_id usable in an LSL query (letters, digits, ``_ . -``); ValueError otherwise."""
    if not isinstance(pid, str) or not _ID_RE.fullmatch(pid):
        raise ValueError(f"participant id must be letters, digits, '_', '.' or '-', got {pid!r}")
    return pid


def stream_info(stream_type: str, participant_id: str, *, rate: float = pylsl.IRREGULAR_RATE,
                desc: dict | None = None, source_id: str = "") -> pylsl.StreamInfo:
    """The StreamInfo of one of the spec's streams for ``participant_id``: numeric
    streams are float64 (values travel exactly), speech, session and robot strings;
    ``desc`` adds text children (the session's scene and calibration)."""
    check_participant_id(participant_id)
    labels = CHANNELS[stream_type]
    fmt = pylsl.cf_double64 if stream_type in SENSOR_STREAMS else pylsl.cf_string
    name = f"{stream_type}.{participant_id}"
    info = pylsl.StreamInfo(name, stream_type, len(labels), rate, fmt, source_id or f"{name}.{time.time_ns()}")
    d = info.desc()
    d.append_child_value("participant", participant_id)
    d.append_child_value("spec", LIVE_SCHEMA)
    chans = d.append_child("channels")
    for label in labels:
        chans.append_child("channel").append_child_value("label", label)
    for key, text in (desc or {}).items():
        d.append_child_value(key, text)
    return info


def outlet(stream_type: str, participant_id: str, **kwargs) -> pylsl.StreamOutlet:
    return pylsl.StreamOutlet(stream_info(stream_type, participant_id, **kwargs))


def push_json(out: pylsl.StreamOutlet, doc: dict, timestamp: float = 0.0) -> None:
    """One JSON object as a sample of a string stream (``timestamp`` 0: now)."""
    out.push_sample([json.dumps(doc, separators=(",", ":"))], timestamp)


def _query(participant_id: str, types) -> str:
    kinds = " or ".join(f"type='{t}'" for t in types)
    return f"desc/participant='{check_participant_id(participant_id)}' and ({kinds})"


def resolve(participant_id: str, types=PERSON_STREAMS, wait_s: float = 10.0) -> tuple[dict, list[str]]:
    """The streams of ``types`` that carry ``desc/participant`` = ``participant_id``,
    waiting up to ``wait_s``: ({type: StreamInfo}, [missing types]).  Where one type
    has several streams the newest (highest created_at) is taken."""
    found: dict[str, pylsl.StreamInfo] = {}
    deadline = time.monotonic() + wait_s
    query = _query(participant_id, types)
    while True:
        left = max(0.0, deadline - time.monotonic())
        for info in pylsl.resolve_bypred(query, len(types), min(left, 1.0) if left > 0 else 0.2):
            t = info.type()
            if t in types and (t not in found or info.created_at() > found[t].created_at()):
                found[t] = info
        missing = [t for t in types if t not in found]
        if not missing or time.monotonic() >= deadline:
            return found, missing


def open_inlet(info: pylsl.StreamInfo, timeout: float = CONNECT_TIMEOUT_S) -> pylsl.StreamInlet:
    """An inlet that does not silently reconnect (a vanished stream raises
    ``pylsl.LostError``, which the loop reads as a loss), connected before it returns."""
    inlet = pylsl.StreamInlet(info, max_buflen=60, recover=False)
    inlet.open_stream(timeout)
    return inlet


def desc_text(info: pylsl.StreamInfo, key: str) -> str:
    """A text child of a (full) StreamInfo's desc ('' where absent)."""
    return info.desc().child_value(key)


def nominal_rate(info: pylsl.StreamInfo) -> float:
    return float(info.nominal_srate())


def local_clock() -> float:
    return pylsl.local_clock()


IRREGULAR_RATE = pylsl.IRREGULAR_RATE
ROBOT_STREAM = ROBOT
