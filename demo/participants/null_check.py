"""The null check of a finished recording (``mrfetch simulate --no-timing-link``):
the same intended events at onsets uniform over the request, independent of speech
(docs/simulator.md).  Only a finished recording can be untied: a live person cannot."""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from demo.participants.behaviour import (
    LOOK_ROLES,
    Event,
    RequestTimeline,
    Scene,
    accidental_pointing,
    fill_head,
    flag_head,
    flag_pointing,
    head_flag_intervals,
    offset_aims,
    pointing_flag_intervals,
    rnd,
)
from demo.participants.person import Person
from demo.participants.simulation_config import SimulationConfig


def place_uniform(rng, events: list[Event], end: float, gap: float, start: float) -> None:
    """Null check: the same events (durations, objects) at onsets uniform over
    [start, end], non-overlapping (uniform spacings), in random order."""
    if not events:
        return
    durs = np.array([e.end - e.onset for e in events])
    free = max(0.0, end - 0.05 - start - float(np.sum(durs + gap)))
    cuts = np.sort(rng.uniform(0.0, free, len(events)))
    order = rng.permutation(len(events))
    t = start
    placed = []
    prev_cut = 0.0
    for k, c in zip(order, cuts):
        t += c - prev_cut
        prev_cut = c
        e = events[k]
        e.onset, e.end = rnd(t), rnd(t + durs[k])
        t += durs[k] + gap
        placed.append(e)
    events[:] = placed


def untie(tl: RequestTimeline, rng, person: Person, scene: Scene, prev_target_id: str | None,
          cfg: SimulationConfig) -> RequestTimeline:
    """The null check of a finished request (``--no-timing-link``): its intended
    fixations and pointing, and its looks at the previews, keep their count,
    durations and objects but are placed at onsets uniform over the request,
    independently of speech; distractors, accidental pointing and tracker flags
    are drawn again around them.  Speech, previews and duration stay.  Needs
    the whole request, so only a recording can do it (a live person cannot)."""
    hc, nc, pc = cfg.head, cfg.hands, cfg.patterns
    target = scene.index[tl.target_id]
    prev = scene.index[prev_target_id] if prev_target_id is not None else None
    end = tl.duration
    moved = [replace(e, links=list(e.links)) for e in tl.head if e.intended or e.role in LOOK_ROLES]
    place_uniform(rng, moved, end, hc.gap_min, pc.min_onset)
    moved.sort(key=lambda e: e.onset)
    guess_windows = [(a, b, scene.index[g]) for a, b, g in display_windows(tl) if g != tl.target_id]
    distract = fill_head(rng, person, scene, target, prev, moved, 0.0, end, guess_windows, cfg)
    offset_aims(rng, distract, cfg)
    head = sorted(moved + distract, key=lambda e: e.onset)
    flag_head(rng, head, 0.0, cfg)
    pointing = {}
    for s in ("left", "right"):
        pointing[s] = [replace(e, links=list(e.links)) for e in tl.pointing[s] if e.intended]
        place_uniform(rng, pointing[s], end, 2 * nc.raise_time, pc.min_onset)
    extra = accidental_pointing(rng, person, scene, target, tl.phrases, 0.0, end, pointing, cfg)
    for s in ("left", "right"):
        pointing[s] = sorted(pointing[s] + extra[s], key=lambda e: e.onset)
        flag_pointing(rng, pointing[s], cfg)
    out = replace(tl, head=head, head_flags=head_flag_intervals(head), pointing=pointing,
                  pointing_flags={s: pointing_flag_intervals(pointing[s]) for s in pointing},
                  patterns=[dict(i) for i in tl.patterns])
    # the copied instances replace the originals in the copied events' links
    same = {id(a): b for a, b in zip(tl.patterns, out.patterns)}
    for e in head + [e for s in pointing.values() for e in s]:
        e.links = [same[id(i)] for i in e.links]
    return out


def display_windows(tl: RequestTimeline):
    """(from, to, object_id) of each displayed guess."""
    t, ids = list(tl.wizard_times), list(tl.wizard_ids)
    return [(t[k], t[k + 1] if k + 1 < len(t) else tl.duration, ids[k]) for k in range(len(t)) if ids[k]]
