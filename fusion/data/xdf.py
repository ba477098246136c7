"""An XDF file of ``mrfetch-live/1`` streams (LabRecorder's, or ``mrfetch live``'s
peers') as a ``mrfetch-dataset/1`` Dataset: the same folder ``mrfetch live
--record`` writes for the session.

pyxdf reads the file with its clock-offset synchronisation (the recorded
ClockOffset chunks), so streams from machines on different clocks line up.  The
person's streams are those whose ``desc/participant`` is the participant; the
session stream's ``desc`` gives the scene and calibration and its samples the
requests; a request's rows are its sensor samples between its ``request_start``
and ``request_end`` (or the next start, or the file's end), merged by the rule of
:mod:`fusion.data.live_streams`; ``target_id`` is the request_start's or the block
the robot handed over (``mrfetch.robot``, where recorded), ``wizard_guess_id`` the
robot's guesses.  A request with neither target is left out and reported.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from fusion.data.dataset import Dataset
from fusion.data.live_streams import (
    HEAD,
    PERSON_STREAMS,
    ROBOT,
    SAME_TIME_S,
    SENSOR_STREAMS,
    SESSION,
    SPEECH,
    RowMerger,
    SessionSampleError,
    label_rows,
    live_dataset,
    merge_samples,
    parse_desc_rows,
    parse_session_sample,
)


class XDFError(ValueError):
    """An XDF file that does not hold a participant's mrfetch-live/1 streams."""


@dataclass
class XDFImport:
    """The dataset and what was left out: requests without a target, malformed session samples."""

    dataset: Dataset
    participant_id: str
    requests: int
    left_out: list = field(default_factory=list)
    malformed: list = field(default_factory=list)


def _first(info: dict, key: str, default=""):
    v = info.get(key)
    if isinstance(v, list):
        v = v[0] if v else default
    return default if v is None else v


def _desc(stream: dict) -> dict:
    d = _first(stream["info"], "desc", None)
    return d if isinstance(d, dict) else {}


def _desc_text(stream: dict, key: str) -> str:
    v = _desc(stream).get(key)
    while isinstance(v, list):
        v = v[0] if v else ""
    return v if isinstance(v, str) else ""


def load_streams(path) -> list[dict]:
    """pyxdf's streams of ``path``, clocks synchronised; XDFError when unreadable."""
    # pyxdf deferred on purpose: optional (extra `live`), only the XDF importer needs it
    import pyxdf

    path = Path(path)
    if not path.is_file():
        raise XDFError(f"{path}: no such file")
    with open(path, "rb") as f:
        if f.read(4) != b"XDF:":  # checked here: pyxdf leaves the file open when it refuses one
            raise XDFError(f"{path}: not an XDF file (it does not start with 'XDF:')")
    try:
        streams, _ = pyxdf.load_xdf(str(path), synchronize_clocks=True, dejitter_timestamps=False)
    except Exception as exc:  # noqa: BLE001 - pyxdf raises many kinds on a damaged file
        raise XDFError(f"{path}: not a readable XDF file ({type(exc).__name__}: {exc})") from None
    return streams


def participants_in(streams) -> list[str]:
    """The participant ids of the session streams, in file order."""
    out = []
    for s in streams:
        if _first(s["info"], "type") == SESSION:
            pid = _desc_text(s, "participant")
            if pid and pid not in out:
                out.append(pid)
    return out


def _samples(stream: dict):
    ts = stream["time_stamps"]
    series = stream["time_series"]
    return [(float(t), list(v)) for t, v in zip(ts, series)]


def import_xdf(path, participant: str | None = None) -> XDFImport:
    """The participant's session in ``path`` (see the module docstring); ``participant``
    may be left out when the file holds one.  XDFError naming the file and what is wrong."""
    path = Path(path)
    streams = load_streams(path)
    pids = participants_in(streams)
    if not pids:
        raise XDFError(f"{path}: no {SESSION} stream with desc/participant")
    if participant is None:
        if len(pids) > 1:
            raise XDFError(f"{path}: holds participants {', '.join(pids)}; choose one with --participant")
        participant = pids[0]
    elif participant not in pids:
        raise XDFError(f"{path}: no participant {participant!r}; it holds {', '.join(pids)}")
    mine: dict[str, dict] = {}
    for s in streams:
        kind = _first(s["info"], "type")
        if kind in PERSON_STREAMS + (ROBOT,) and _desc_text(s, "participant") == participant:
            if kind in mine and len(s["time_stamps"]) <= len(mine[kind]["time_stamps"]):
                continue  # two of a kind: the one with more samples (a restarted outlet's empty twin)
            mine[kind] = s
    session = mine[SESSION]
    try:
        objects = parse_desc_rows(_desc_text(session, "scene"), f"{path}: desc/scene")
        calibration = parse_desc_rows(_desc_text(session, "calibration"), f"{path}: desc/calibration")
    except ValueError as exc:
        raise XDFError(str(exc)) from None
    if not objects:
        raise XDFError(f"{path}: the session stream of {participant} has no desc/scene")

    malformed, events = [], []
    for ts, values in _samples(session):
        try:
            events.append((ts, parse_session_sample(values[0])))
        except SessionSampleError as exc:
            malformed.append(f"t={ts:.3f}: {exc}")
    events.sort(key=lambda e: e[0])
    guesses: dict[int, list] = {}
    handed: dict[int, str] = {}
    if ROBOT in mine:
        for _, values in _samples(mine[ROBOT]):
            try:
                doc = json.loads(values[0])
            except ValueError:
                continue
            if not isinstance(doc, dict):
                continue
            if doc.get("event") == "guess":
                guesses.setdefault(doc.get("request_id"), []).append((float(doc["preview_start"]),
                                                                        str(doc["object_id"])))
            elif doc.get("event") == "handover":
                handed[doc.get("request_id")] = str(doc.get("object_id", ""))

    samples = sorted(((ts, k, v) for k in SENSOR_STREAMS + (SPEECH,) if k in mine for ts, v in _samples(mine[k])),
                     key=lambda x: x[0])
    starts = [(ts, doc) for ts, doc in events if doc["event"] == "request_start"]
    ends = [ts for ts, doc in events if doc["event"] in ("request_end", "session_end")]
    merger = RowMerger(participant)
    rows, left_out, k, n = [], [], 0, 0
    for j, (t0, doc) in enumerate(starts):
        nxt = starts[j + 1][0] if j + 1 < len(starts) else math.inf
        t_end = min([e for e in ends if e >= t0] + [nxt])
        while k < len(samples) and samples[k][0] < t0 - SAME_TIME_S:  # the person's state before the request
            merger.update(samples[k][1], samples[k][2])
            k += 1
        chunk = []
        while k < len(samples) and samples[k][0] <= t_end + SAME_TIME_S and samples[k][0] < nxt - SAME_TIME_S:
            chunk.append(samples[k])
            k += 1
        rid = int(doc["request_id"])
        target = doc.get("target_id") or handed.get(rid, "")
        merger.begin(rid, target)
        req_rows = merge_samples(chunk, merger, t0)
        if not target:
            left_out.append(rid)
            continue
        if req_rows:
            rows += label_rows(req_rows, target, guesses.get(rid, []))
            n += 1
    if not rows:
        raise XDFError(f"{path}: participant {participant} has no request with rows and a target")
    rate = float(_first(mine[HEAD]["info"], "nominal_srate", 0) or 0) if HEAD in mine else 0.0
    ds = live_dataset(participant, objects, calibration, rows, rate if rate > 0 else "event",
                      source=f"{path.name} {participant}")
    return XDFImport(ds, participant, n, left_out, malformed)
