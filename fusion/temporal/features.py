"""Events of the temporal prior and the per-object lag vectors.

Events (docs/model.md):
  * head fixation intervals: maximal runs of rows with head_fixation = 1 and the
    head observed; pointing intervals per hand: runs with ``*_pointing`` = 1 and
    the hand tracked.  A run is also split where the mapped point jumps by more
    than ``jump_m`` between consecutive rows: event-sampled recordings need not
    hold a row between two back-to-back fixations, and a jump of the aimed point
    is a new fixation.  An interval's onset is the t of its first row.
  * speech events: the onset (first rising edge of ``speaking``), and each row at
    which new attribute or deictic words first appear in the hypothesis (words
    recognised together form one event).
For a speech event of time T_s, the score is taken at the first row with
t >= T_s + after (causal: a live filter can do the same), over the intervals
whose onset lies in [T_s - window, T_s + after].  Each interval belongs to the
object nearest to its mean mapped point over its rows so far.  For object i and
modality m, the interval of i with the onset nearest to T_s is paired with the
event: dT_m = T_s - onset; no such interval leaves dT_m missing (NaN).
An event whose window has not closed when the request ends is never scored.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EVENT_TYPES = ("onset", "deictic", "attribute")
TIMING_MODALITIES = ("head", "left", "right")
# A jump of the aimed point this large starts a new interval.  Head only: finger
# rays are noisier, and pointing has its own on/off flag at both edges anyway.
JUMP_M = {"head": 0.06, "left": np.inf, "right": np.inf}


N_CANDIDATES = 4  # intervals per object and modality kept per event (the nearest to T_s)


@dataclass
class TimingFeatures:
    """Per speech event of one participant: request r, type, the row where the
    score is applied, T_s, and X (E, N, 3) lags (dT_h, dT_l, dT_r) per object
    paired with offset 0.  ``C`` (E, N, 3, K) keeps each object's candidate lags
    (its intervals in the window, by onset) so that :meth:`paired` can pair them
    with another offset per event type without recomputing anything."""

    request: np.ndarray
    etype: np.ndarray  # index into EVENT_TYPES
    row: np.ndarray  # participant-local row index where the event is scored
    time: np.ndarray
    X: np.ndarray
    C: np.ndarray | None = None

    def of_request(self, r: int) -> np.ndarray:
        return np.flatnonzero(self.request == r)

    def paired(self, delays=None, sel=None) -> np.ndarray:
        """Lag vectors (E, N, 3) (rows ``sel`` only, if given) with each event of
        type e paired to the candidate nearest to ``delays[e]``."""
        if delays is None or self.C is None or not np.any(delays):
            return self.X if sel is None else self.X[sel]
        C = self.C if sel is None else self.C[sel]
        etype = self.etype if sel is None else self.etype[sel]
        return pair_candidates(C, np.asarray(delays, float)[etype])


def pair_candidates(C: np.ndarray, delay: np.ndarray) -> np.ndarray:
    """For each event (delay per event), the candidate lag nearest to the delay
    (ties: the earliest onset, i.e. the first candidate); NaN where none."""
    dist = np.abs(C - delay[:, None, None, None])
    dist = np.where(np.isnan(dist), np.inf, dist)
    k = np.argmin(dist, axis=-1)
    X = np.take_along_axis(C, k[..., None], axis=-1)[..., 0]
    return X


def _runs(flag: np.ndarray, points: np.ndarray, a: int, b: int, jump_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (exclusive) row indices of runs of True in flag[a:b], split
    where consecutive points differ by more than jump_m."""
    f = flag[a:b]
    new = f.copy()
    if len(f) > 1:
        step = np.linalg.norm(np.diff(points[a:b], axis=0), axis=1)
        cont = f[1:] & f[:-1] & ~(step > jump_m)
        new[1:] = f[1:] & ~cont
    starts = np.flatnonzero(new)
    # a run ends at the next start or at the first row whose flag is off
    off = np.flatnonzero(~f)
    nxt_start = np.r_[starts[1:], len(f)]
    if off.size:
        idx = np.searchsorted(off, starts)
        nxt_off = np.where(idx < off.size, off[np.minimum(idx, off.size - 1)], len(f))
    else:
        nxt_off = np.full(len(starts), len(f))
    ends = np.minimum(nxt_start, nxt_off)
    return starts + a, ends + a


def speech_events(part, r: int) -> list[tuple[int, int]]:
    """(event type index, row) of the speech events of request r, in row order."""
    a, b = part.offsets[r], part.offsets[r + 1]
    hit = np.flatnonzero(part.speaking[a:b])
    events = [(a + int(hit[0]), 0)] if hit.size else []
    events += [(k, 1) for k in (a + np.flatnonzero(part.deictic_new[a:b] > 0)).tolist()]
    lo, hi = np.searchsorted(part.change_row, [a, b])
    added = part.change_row[lo:hi][part.change_count[lo:hi] > 0]
    events += [(k, 2) for k in np.unique(added).tolist()]
    return [(e, k) for k, e in sorted(events)]


def timing_features(part, window_s: float = 3.0, after_s: float = 1.0, jump_m: dict | None = None) -> TimingFeatures:
    """The lag vectors of every speech event of a participant (vectorised per event)."""
    N = part.n_objects
    jump_m = JUMP_M if jump_m is None else jump_m
    flags = {"head": part.fixation, "left": part.pointing["left"], "right": part.pointing["right"]}
    csum = {}
    for m in TIMING_MODALITIES:
        p = np.where(flags[m][:, None], part.points[m], 0.0)
        csum[m] = np.vstack([np.zeros((1, 2)), np.cumsum(p, axis=0)])
    req, ety, rows, times, Xs, Cs = [], [], [], [], [], []
    for r in range(len(part.target)):
        a, b = part.offsets[r], part.offsets[r + 1]
        if b == a:
            continue
        t = part.t[a:b]
        runs = {m: _runs(flags[m], part.points[m], a, b, jump_m[m]) for m in TIMING_MODALITIES}
        for etype, k in speech_events(part, r):
            ts = part.t[k]
            j = np.searchsorted(t, ts + after_s, side="left")
            if j >= b - a:
                continue  # the window never closes within this request
            k_score = a + j
            X = np.full((N, 3), np.nan)
            Cand = np.full((N, 3, N_CANDIDATES), np.nan)
            for mi, m in enumerate(TIMING_MODALITIES):
                starts, ends = runs[m]
                onsets = part.t[starts] if starts.size else np.zeros(0)
                sel = (onsets >= ts - window_s) & (onsets <= ts + after_s) & (starts <= k_score)
                if not sel.any():
                    continue
                s, e = starts[sel], np.minimum(ends[sel], k_score + 1)
                mean = (csum[m][e] - csum[m][s]) / (e - s)[:, None]
                d2 = ((mean[:, None, :] - part.objects_xy[None, :, :]) ** 2).sum(axis=2)
                owner = np.argmin(d2, axis=1)
                lag = ts - onsets[sel]
                for i in np.unique(owner):
                    li = lag[owner == i]
                    X[i, mi] = li[np.argmin(np.abs(li))]
                    keep = np.sort(np.argsort(np.abs(li), kind="stable")[:N_CANDIDATES])  # nearest, in onset order
                    Cand[i, mi, : keep.size] = li[keep]
            req.append(r)
            ety.append(etype)
            rows.append(k_score)
            times.append(ts)
            Xs.append(X)
            Cs.append(Cand)
    X = np.stack(Xs) if Xs else np.zeros((0, N, 3))
    C = np.stack(Cs) if Cs else np.zeros((0, N, 3, N_CANDIDATES))
    return TimingFeatures(np.array(req, np.int64), np.array(ety, np.int64), np.array(rows, np.int64),
                          np.array(times, float), X, C)


def recognition_delays(part) -> np.ndarray:
    """Per request of ``part`` with speech, the delay from speech onset (voice
    activity) to the first non-empty hypothesis (s), negative ones left out."""
    d = []
    said = (part.texts != "")[part.text_code]
    for r in range(len(part.target)):
        a, b = part.offsets[r], part.offsets[r + 1]
        nonempty = np.flatnonzero(said[a:b])
        if nonempty.size and np.any(part.speaking[a:b]):
            d.append(part.t[a + nonempty[0]] - part.onset[r])
    d = np.asarray(d, dtype=float)
    return d[d >= 0]


def median_delay(delays: np.ndarray) -> float:
    """The recognition delay of a set of :func:`recognition_delays`: their median (0 if none)."""
    return float(np.median(delays)) if delays.size else 0.0


def recognition_delay(parts) -> float:
    """Median delay from speech onset (voice activity) to the first non-empty
    hypothesis (s): how late the recogniser shows a word, measured without labels."""
    return median_delay(np.concatenate([recognition_delays(p) for p in parts]) if parts else np.zeros(0))


class LiveTimingTracker:
    """The same lag vectors computed incrementally, one row at a time.

    ``observe(t, fixation, pointing_left, pointing_right, points, speaking,
    new_deictic, new_attribute)`` returns the list of (event type, X (N, 3)) whose
    windows close at this row.
    """

    def __init__(self, objects_xy: np.ndarray, window_s: float = 3.0, after_s: float = 1.0, jump_m: dict | None = None,
                 delays=None):
        self.objects_xy = np.asarray(objects_xy, float)
        self.window_s = window_s
        self.after_s = after_s
        self.jump_m = JUMP_M if jump_m is None else jump_m
        self.delays = np.zeros(len(EVENT_TYPES)) if delays is None else np.asarray(delays, float)
        self.reset()

    def reset(self):
        # per modality: list of [onset, sum_xy (2,), count, open]
        self.runs = {m: [] for m in TIMING_MODALITIES}
        self.last_point = {m: None for m in TIMING_MODALITIES}
        self.pending: list[tuple[int, float]] = []
        self.spoke = False

    def observe(self, t, flags: dict, points: dict, speaking: bool, new_deictic: bool, new_attribute: bool):
        for m in TIMING_MODALITIES:
            runs = self.runs[m]
            on = bool(flags[m])
            prev = self.last_point[m]
            self.last_point[m] = np.array(points[m], float)
            if on:
                jumped = prev is not None and np.linalg.norm(self.last_point[m] - prev) > self.jump_m[m]
                if runs and runs[-1][3] and not jumped:
                    runs[-1][1] = runs[-1][1] + points[m]
                    runs[-1][2] += 1
                else:
                    if runs:
                        runs[-1][3] = False
                    runs.append([t, np.array(points[m], float), 1, True])
            elif runs and runs[-1][3]:
                runs[-1][3] = False
        if speaking and not self.spoke:
            self.pending.append((0, t))
            self.spoke = True
        if new_deictic:
            self.pending.append((1, t))
        if new_attribute:
            self.pending.append((2, t))
        ready = [(e, ts) for e, ts in self.pending if t >= ts + self.after_s]
        self.pending = [(e, ts) for e, ts in self.pending if t < ts + self.after_s]
        out = []
        N = len(self.objects_xy)
        for etype, ts in ready:
            X = np.full((N, 3), np.nan)
            delay = self.delays[etype]
            for mi, m in enumerate(TIMING_MODALITIES):
                cands: dict[int, list] = {}
                for onset, sxy, cnt, _ in self.runs[m]:
                    if not (ts - self.window_s <= onset <= ts + self.after_s):
                        continue
                    mean = sxy / cnt
                    i = int(np.argmin(((mean[None, :] - self.objects_xy) ** 2).sum(axis=1)))
                    cands.setdefault(i, []).append(ts - onset)
                for i, lags in cands.items():
                    lags = np.asarray(lags)
                    # the same candidates and rule as timing_features + pair_candidates
                    keep = np.sort(np.argsort(np.abs(lags), kind="stable")[:N_CANDIDATES])
                    c = lags[keep]
                    X[i, mi] = c[np.argmin(np.abs(c - delay))]
            out.append((etype, X))
        return out
