"""Cross-row and cross-file checks of ``mrfetch-dataset/1`` (docs/dataset.md).

Per-value checks (types, empty required fields, ragged rows) happen while
parsing, in :mod:`fusion.data.reader`; this module checks what needs whole
columns: request structure, ``t`` order, scene membership of ids, duplicates.
Values that already failed to parse are skipped so one bad field is reported
once, not again as every consequence of it.
"""
from __future__ import annotations

import re

import numpy as np

from fusion.data.parsed import ParsedTable, Problems
from fusion.data.schema import CALIBRATION_MODALITIES

_WORD = re.compile(r"[a-z]+(?:[-_][a-z]+)*", re.ASCII)


def _prev_same(*cols: np.ndarray) -> np.ndarray:
    """Mask (n,): row i has the same values as row i-1 in every column."""
    n = len(cols[0])
    same = np.zeros(n, bool)
    if n > 1:
        same[1:] = True
        for c in cols:
            same[1:] &= c[1:] == c[:-1]
    return same


def check_objects(ob: ParsedTable, problems: Problems) -> dict[str, set[str]]:
    """Duplicate ids and vocabulary words; returns each participant's object ids."""
    scene: dict[str, set[str]] = {}
    first: dict[tuple[str, str], int] = {}
    ok = ob.ok("participant_id") & ob.ok("object_id")
    pids, oids, lines = ob.columns["participant_id"], ob.columns["object_id"], ob.lines
    for i in np.flatnonzero(ok).tolist():
        key = (pids[i], oids[i])
        if key in first:
            problems.add(ob.file, lines[i], "object_id",
                         f"duplicate object_id {oids[i]!r} in participant {pids[i]!r}'s scene "
                         f"(first at line {first[key]})")
        else:
            first[key] = int(lines[i])
            scene.setdefault(pids[i], set()).add(oids[i])
    for col in ("colour", "shape", "size"):
        if col not in ob.present:
            continue
        vals = ob.columns[col]
        good = {v for v in set(vals.tolist()) if _WORD.fullmatch(v)}
        for i in np.flatnonzero(ob.ok(col)).tolist():
            if vals[i] not in good:
                problems.add(ob.file, lines[i], col, f"expected a lowercase word, found {vals[i]!r}")
    return scene


def check_datapoints(dp: ParsedTable, scene: dict[str, set[str]] | None, problems: Problems) -> set[str]:
    """Request structure, ``t`` order and ids in the scene; returns the participants seen."""
    f, lines, n = dp.file, dp.lines, len(dp)
    pid, rid, t = dp.columns["participant_id"], dp.columns["request_id"], dp.columns["t"]
    target, guess = dp.columns["target_id"], dp.columns["wizard_guess_id"]
    if n == 0:
        return set()
    structure_ok = {"participant_id", "request_id"} <= dp.present and not (
        "participant_id" in dp.bad or "request_id" in dp.bad)

    # t: non-decreasing inside a request (the reader refused a t that is not finite)
    t_ok = dp.ok("t")
    participants = set(pid.tolist())
    if not structure_ok:
        return participants

    same_req = _prev_same(pid, rid)
    if "t" in dp.present:
        fin = t_ok & np.isfinite(t)
        dec = np.zeros(n, bool)
        dec[1:] = same_req[1:] & fin[1:] & fin[:-1] & (t[1:] < t[:-1])
        for i in np.flatnonzero(dec).tolist():
            problems.add(f, lines[i], "t",
                         f"t decreases within request {rid[i]} of {pid[i]!r}: {t[i]!r} after {t[i - 1]!r} "
                         f"(line {lines[i - 1]})")

    # runs of participants and of requests
    p_starts = np.flatnonzero(~_prev_same(pid)).tolist()
    p_seen: dict[str, int] = {}
    for i in p_starts:
        if pid[i] in p_seen:
            problems.add(f, lines[i], "participant_id",
                         f"rows of participant {pid[i]!r} are not contiguous (they also start at line "
                         f"{p_seen[pid[i]]})")
        else:
            p_seen[pid[i]] = int(lines[i])
    r_starts = np.flatnonzero(~same_req).tolist()
    r_seen: dict[tuple[str, int], int] = {}
    by_participant: dict[str, list[int]] = {}
    for i in r_starts:
        key = (pid[i], int(rid[i]))
        if key in r_seen:
            problems.add(f, lines[i], "request_id",
                         f"rows of request {key[1]} of {key[0]!r} are not contiguous (it also starts at "
                         f"line {r_seen[key]})")
            continue
        r_seen[key] = int(lines[i])
        by_participant.setdefault(pid[i], []).append(i)
    for p, starts in by_participant.items():
        prev = None
        for i in starts:
            r = int(rid[i])
            if r < 0:
                problems.add(f, lines[i], "request_id", f"request_id must be 0 or more, found {r}")
            elif prev is not None and r < prev:
                problems.add(f, lines[i], "request_id",
                             f"requests of {p!r} out of order: request {r} after request {prev}")
            prev = r if prev is None else max(prev, r)
        ids = sorted({int(rid[i]) for i in starts if rid[i] >= 0})
        have = set(ids)
        for m in range(ids[-1] if ids else 0):
            if m not in have:
                nxt = min((i for i in starts if rid[i] > m), key=lambda i: rid[i])
                problems.add(f, lines[nxt], "request_id",
                             f"request {m} of {p!r} has no rows (request ids of a participant must run "
                             f"0..n-1 without gaps)")

    # target constant inside a request
    if "target_id" in dp.present:
        t_ok = dp.ok("target_id")
        change = same_req & ~_prev_same(target) & t_ok
        change[1:] &= t_ok[:-1]
        for i in np.flatnonzero(change).tolist():
            problems.add(f, lines[i], "target_id",
                         f"target_id changes within request {rid[i]} of {pid[i]!r}: {target[i]!r} after "
                         f"{target[i - 1]!r}")

    # ids in the participant's scene
    if scene is not None:
        for i in p_starts:
            if pid[i] not in scene and p_seen.get(pid[i]) == lines[i]:
                problems.add(f, lines[i], "participant_id",
                             f"participant {pid[i]!r} has no scene in objects.csv")
        for col, values in (("target_id", target), ("wizard_guess_id", guess)):
            if col not in dp.present:
                continue
            ok = dp.ok(col)
            for i in np.flatnonzero(~_prev_same(pid, values) & ok).tolist():
                v, objs = values[i], scene.get(pid[i])
                if v and objs is not None and v not in objs:
                    problems.add(f, lines[i], col,
                                 f"{v!r} is not an object of participant {pid[i]!r}'s scene")
    return participants


def check_calibration(cal: ParsedTable, problems: Problems) -> None:
    f, lines = cal.file, cal.lines
    if "modality" in cal.present:
        mod = cal.columns["modality"]
        bad_values = set(mod.tolist()) - set(CALIBRATION_MODALITIES) - {""}
        if bad_values:
            for i in np.flatnonzero(np.isin(mod, list(bad_values))).tolist():
                problems.add(f, lines[i], "modality",
                             f"expected one of {', '.join(CALIBRATION_MODALITIES)}, found {mod[i]!r}")
    if "t" in cal.present:
        t = cal.columns["t"]
        t_ok = cal.ok("t")
        same = _prev_same(cal.columns["participant_id"], cal.columns["modality"], cal.columns["point_id"])
        fin = t_ok & np.isfinite(t)
        dec = np.zeros(len(t), bool)
        dec[1:] = same[1:] & fin[1:] & fin[:-1] & (t[1:] < t[:-1])
        for i in np.flatnonzero(dec).tolist():
            problems.add(f, lines[i], "t", f"t decreases within a calibration point: {t[i]!r} after {t[i - 1]!r}")


def check_tables(parsed: dict[str, ParsedTable | None], problems: Problems) -> None:
    """All cross-row checks over the parsed files (any of which may be None)."""
    ob, dp, cal = parsed.get("objects"), parsed.get("datapoints"), parsed.get("calibration")
    scene = check_objects(ob, problems) if ob is not None else None
    seen = check_datapoints(dp, scene, problems) if dp is not None else set()
    if ob is not None and dp is not None and "participant_id" not in dp.bad:
        first: dict[str, int] = {}
        pids = ob.columns["participant_id"]
        for i in np.flatnonzero(ob.ok("participant_id")).tolist():
            first.setdefault(pids[i], int(ob.lines[i]))
        for p, line in first.items():
            if p not in seen:
                problems.add(ob.file, line, "participant_id",
                             f"participant {p!r} has a scene but no requests in {dp.file}")
    if cal is not None:
        check_calibration(cal, problems)
