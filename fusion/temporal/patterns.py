"""Temporal patterns (the paper's Q1) and person dependence (Q3).

``population_priors`` fits the temporal priors on every participant;
``describe_patterns`` turns the densest GMM regions into readable patterns;
``person_report`` MAP-adapts the priors to each person with all of their
requests and compares the adapted means with the population's;
``plot_timeline`` draws one request like the paper's Figure 3.

Lags of word events are measured at the time a word first appears in the
recogniser's hypothesis (what a recording shows).  The report also states them
relative to when the word was spoken, subtracting the recognition delay
estimated from the data itself: the median time from speech onset (voice
activity, no recogniser involved) to the first recognised word, over all
requests.  That estimate is rough (it includes the first word's duration, and
words differ in length).  The filter itself needs no such
correction (a constant delay shifts a GMM's means and nothing else).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fusion.config import FilterConfig
from fusion.data import atomic
from fusion.filter.spatial_language import phrase_spans, phrase_table
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary
from fusion.temporal.features import EVENT_TYPES, TIMING_MODALITIES, speech_events
from fusion.temporal.tp_model import TPModel

MODALITY_WORDS = {"head": "head fixation", "left": "left-hand pointing", "right": "right-hand pointing"}
EVENT_WORDS = {"onset": "speech onset", "deictic": "a deictic word", "attribute": "an attribute word"}


# EM starts per mixture.  The description is fitted once, on everyone, so it can
# afford several; one start can stop in a poor optimum, BIC then picks too few
# components and a pattern's mode moves by a tenth of a second.
PATTERN_N_INIT = 5


def population_priors(prepared, config: FilterConfig = FilterConfig()) -> TPModel:
    return TPModel(config, n_init=PATTERN_N_INIT).fit(prepared.parts, prepared.feats)


@dataclass(frozen=True)
class Pattern:
    event: str
    modality: str
    lag_s: float  # dT = T_speech - T_modality; words: relative to when the word was spoken (estimated)
    sd_s: float
    weight: float  # mixture weight of the component
    component: int
    n_observed: int  # training vectors observing this modality
    delay_s: float = 0.0  # recognition delay added back for word events (lag to recognition = lag_s + delay_s)

    @property
    def recognised_lag_s(self) -> float:
        """The lag to when the word first appeared in the hypothesis: what the data shows."""
        return self.lag_s + self.delay_s

    def sentence(self) -> str:
        def when(x):
            return f"{abs(x):.2f} s {'before' if x >= 0 else 'after'}"

        what = f"{MODALITY_WORDS[self.modality]} {when(self.recognised_lag_s)} {EVENT_WORDS[self.event]}"
        if self.event != "onset":
            what += f" is recognised (about {when(self.lag_s)} it is spoken)"
        return what + f" (sd {self.sd_s:.2f} s, component weight {self.weight:.2f}, {self.n_observed} observations)"

    def to_dict(self) -> dict:
        return {"event": self.event, "modality": self.modality, "lag_s": self.lag_s,
                "recognised_lag_s": self.recognised_lag_s, "sd_s": self.sd_s, "weight": self.weight,
                "component": self.component, "n_observed": self.n_observed, "text": self.sentence()}


LAG_GRID = np.linspace(-4.0, 6.0, 4001)  # s, 2.5 ms steps


def _marginal_mode(weights, means, sds):
    """Mode of a 1-D Gaussian mixture (on LAG_GRID), its half width at half
    maximum expressed as a Gaussian sd, and the component that dominates there."""
    z = (LAG_GRID[:, None] - means[None, :]) / sds[None, :]
    comp = weights[None, :] * np.exp(-0.5 * z * z) / (sds[None, :] * np.sqrt(2 * np.pi))
    dens = comp.sum(axis=1)
    i = int(np.argmax(dens))
    above = dens >= dens[i] / 2
    lo = i
    while lo > 0 and above[lo - 1]:
        lo -= 1
    hi = i
    while hi < len(dens) - 1 and above[hi + 1]:
        hi += 1
    hwhm = 0.5 * (LAG_GRID[hi] - LAG_GRID[lo])
    return float(LAG_GRID[i]), float(hwhm / np.sqrt(2 * np.log(2))), int(np.argmax(comp[i]))


def describe_patterns(tp: TPModel, delay: float, gmms=None) -> list[Pattern]:
    """For each event type and each modality its prior covers, the densest point
    of that modality's marginal density (the mode of the 1-D mixture), with its
    width as a Gaussian-equivalent sd and the component that dominates there.
    Word lags are shifted by ``delay`` to be relative to when the word was
    spoken (``delay`` 0 keeps them relative to when it was recognised)."""
    gmms = tp.gmms_ if gmms is None else gmms
    out = []
    for name in EVENT_TYPES:
        if name not in gmms:
            continue
        g = gmms[name]
        dims = tp.dims_[name]
        shift = 0.0 if name == "onset" else delay
        n_obs = dict(zip(dims.tolist(), tp.observed_counts_[name]))
        sd = np.sqrt(np.stack([np.diag(c) for c in g.covariances_]))  # (k, d)
        for j, d in enumerate(dims):
            mode, width, k = _marginal_mode(g.weights_, g.means_[:, j], sd[:, j])
            out.append(Pattern(name, TIMING_MODALITIES[d], mode - shift, width, float(g.weights_[k]), k,
                               int(n_obs.get(int(d), 0)), shift))
    return out


def person_report(prepared, tp: TPModel, delay: float) -> list[dict]:
    """Per person: each event type's densest component mean after MAP adaptation
    to all of that person's requests, against the population's."""
    rows = []
    population = {(p.event, p.modality): p for p in describe_patterns(tp, delay)}
    for part, feat in zip(prepared.parts, prepared.feats):
        adapted = {}
        n = {}
        adapters = tp.adapters()
        for e, name in enumerate(EVENT_TYPES):
            if name not in tp.gmms_:
                continue
            sel = np.flatnonzero(feat.etype == e)
            x = tp.intentional_lags(name, feat.paired(tp.delays_, sel), part.target[feat.request[sel]])
            ad = adapters[name]
            if len(x):
                ad.accumulate(x)
            adapted[name] = ad.adapted()
            n[name] = len(x)
        mine = describe_patterns(tp, delay, gmms=adapted)
        for p in mine:
            pop = population.get((p.event, p.modality))
            # same component as the population's densest one, adapted
            comp = pop.component if pop else p.component
            mean = adapted[p.event].means_[comp][list(tp.dims_[p.event]).index(TIMING_MODALITIES.index(p.modality))]
            shift = 0.0 if p.event == "onset" else delay
            rows.append({"participant_id": part.participant_id, "event": p.event, "modality": p.modality,
                         "population_lag_s": pop.lag_s if pop else float("nan"),
                         "adapted_lag_s": float(mean) - shift,
                         "shift_s": float(mean) - shift - (pop.lag_s if pop else float("nan")),
                         "n_samples": n[p.event]})
    return rows


# A flagged head interval is drawn as a fixation only when it is one: the mapped
# point stays within FIXATION_RADIUS_M of where the interval started (else a new
# fixation begins there, as when the tracker misses the movement between two),
# and it lasts at least FIXATION_MIN_S (shorter flags are the tracker's spurious
# ones during head movements).  Pointing intervals are drawn as flagged.
FIXATION_RADIUS_M = 0.06
FIXATION_MIN_S = 0.2


def fixation_segments(t: np.ndarray, flag: np.ndarray, points: np.ndarray, t_end: float,
                      radius: float = FIXATION_RADIUS_M, min_s: float = FIXATION_MIN_S) -> list[tuple[int, float, float]]:
    """[(first row, start, end)] of the real fixations among one request's rows:
    flagged runs split where the mapped point (n, 2) moves more than ``radius``
    from the segment's first point, segments shorter than ``min_s`` dropped.  A
    segment ends at the next segment's first row, or at the row where the flag
    drops (``t_end`` after the last row)."""
    out = []
    f = np.asarray(flag, bool)
    d = np.diff(np.r_[0, f.astype(np.int8), 0])
    for s, e in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
        starts = [s]
        for k in range(s + 1, e):
            p0, p = points[starts[-1]], points[k]
            if np.isfinite(p0).all() and np.isfinite(p).all() and np.hypot(*(p - p0)) > radius:
                starts.append(k)
        bounds = starts + [e]
        for k0, k1 in zip(bounds[:-1], bounds[1:]):
            t0, t1 = t[k0], (t[k1] if k1 < len(t) else t_end)
            if t1 - t0 >= min_s:
                out.append((int(k0), float(t0), float(t1)))
    return out


def word_levels(extents: list[tuple[float, float]], gap: float) -> list[int]:
    """The lowest text row on which each word (x0, x1), in time order, clears the
    words already placed there by ``gap`` (greedy interval packing)."""
    ends: list[float] = []
    levels = []
    for x0, x1 in extents:
        for lvl, end in enumerate(ends):
            if x0 >= end + gap:
                ends[lvl] = x1
                levels.append(lvl)
                break
        else:
            ends.append(x1)
            levels.append(len(ends) - 1)
    return levels


def plot_timeline(part, feat, r: int, tp: TPModel, delay: float, path, patterns=None, *,
                  vocabulary: Vocabulary = DEFAULT_VOCABULARY, beliefs: dict | None = None):
    """A request's events like the paper's Figure 3: a row per modality, the real
    fixations (:func:`fixation_segments`) and pointing on the target dark and
    elsewhere light, pattern windows shaded around the speech events, and the
    recognised words on top, each placed when it first appears, on as many text
    rows as they need not to overlap; spatial phrases (``vocabulary``'s) are red
    and named.  ``beliefs`` ({label: (n,) belief in the target at each row of the
    request}) adds a panel below with those curves."""
    # matplotlib deferred on purpose: heavy to import, and only plots need it.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    patterns = describe_patterns(tp, delay) if patterns is None else patterns
    a, b = part.offsets[r], part.offsets[r + 1]
    t = part.t[a:b]
    t_end = t[-1] if len(t) else 1.0
    flags = {"head": part.fixation, "left": part.pointing["left"], "right": part.pointing["right"]}
    if beliefs:
        fig, (ax, bx) = plt.subplots(2, 1, figsize=(12, 5.4), dpi=110, sharex=True,
                                     gridspec_kw={"height_ratios": [3.2, 1.4]})
    else:
        fig, ax = plt.subplots(figsize=(12, 3.8), dpi=110)
        bx = None
    lanes = {"head": 2, "left": 1, "right": 0}
    for m in TIMING_MODALITIES:
        pts = part.points[m][a:b]
        if m == "head":
            segments = fixation_segments(t, flags[m][a:b], pts, t_end)
        else:
            segments = [(k0, t0, t1) for k0, t0, t1 in fixation_segments(t, flags[m][a:b], pts, t_end,
                                                                           radius=np.inf, min_s=0.0)]
        bounds = [k for k, _, _ in segments] + [len(t)]
        for (k0, t0, t1), k1 in zip(segments, bounds[1:]):
            seg = pts[k0 : max(k1, k0 + 1)]
            seg = seg[np.isfinite(seg).all(axis=1)]
            if not len(seg):
                continue
            owner = int(np.argmin(((part.objects_xy - seg.mean(axis=0)) ** 2).sum(axis=1)))
            ax.add_patch(Rectangle((t0, lanes[m] - 0.35), max(t1 - t0, 0.05), 0.7,
                                   facecolor="black" if owner == part.target[r] else "white", edgecolor="black",
                                   lw=0.8))
    if part.speaking[a:b].any():
        ax.axvline(part.onset[r], color="tab:blue", lw=1, ls="--")
        if bx is not None:
            bx.axvline(part.onset[r], color="tab:blue", lw=1, ls="--")
    by_event = {}
    for p in patterns:
        by_event.setdefault(p.event, []).append(p)
    for etype, k in speech_events(part, r):
        name = EVENT_TYPES[etype]
        ts = part.t[k]
        for p in by_event.get(name, []):
            shift = 0.0 if name == "onset" else delay
            centre = ts - shift - p.lag_s
            ax.add_patch(Rectangle((centre - p.sd_s, lanes[p.modality] - 0.48), 2 * p.sd_s, 0.96,
                                   facecolor="grey", alpha=0.35, edgecolor="none"))
    ax.set_xlim(0, t_end)
    # speech: the words new in each hypothesis, at the row they appear; spatial phrases in red
    phrases = phrase_table(vocabulary.spatial)
    # A word belongs to a phrase if the request's last hypothesis still has it there
    # ("next" is marked once "to" has followed it).
    final = part.texts[part.text_code[b - 1]].split() if b > a else []
    relation_of = {j: rel for rel, i0, i1 in phrase_spans(final, phrases) for j in range(i0, i1)}
    said = []
    prev = ""
    for k in range(a, b):
        text = part.texts[part.text_code[k]]
        if text == prev:
            continue
        words = text.split()
        old = prev.split()
        n_new = len(words) - len(old) if words[: len(old)] == old else 1
        for j in range(max(len(words) - n_new, 0), len(words)):
            kept = j < len(final) and final[j] == words[j]
            said.append((part.t[k], words[j], relation_of.get(j) if kept else None, j if kept else -1))
        prev = text
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    to_data = ax.transData.inverted()
    texts, extents = [], []
    for tk, w, rel, _ in said:
        txt = ax.text(tk, 0, w, fontsize=7, va="bottom", color="tab:red" if rel else "black",
                      fontweight="bold" if rel else "normal")
        ext = txt.get_window_extent(renderer)
        x0 = to_data.transform((ext.x0, ext.y0))[0]
        x1 = to_data.transform((ext.x1, ext.y0))[0]
        texts.append(txt)
        extents.append((x0, x1))
    levels = word_levels(extents, gap=0.004 * t_end)
    n_levels = max(levels, default=0) + 1
    base = 2.75
    for txt, lvl in zip(texts, levels):
        txt.set_y(base + 0.32 * lvl)
    top = base + 0.32 * n_levels + 0.1
    ax.set_yticks([lanes[k] for k in ("right", "left", "head")] + [base + 0.16 * n_levels],
                  ["right hand", "left hand", "head", "speech"])
    ax.set_ylim(-0.7, top)
    title = (f"participant {part.participant_id}, request {part.request_ids[r]}: black = on the target, "
             "white = elsewhere, grey = expected pattern timing, red = spatial phrase")
    ax.set_title(title, fontsize=9)
    if bx is not None:
        for (label, p_target), style in zip(beliefs.items(), ("-", "--", ":", "-.")):
            bx.plot(t, p_target, ls=style, lw=1.3, label=label, drawstyle="steps-post")
        bx.set_ylim(-0.02, 1.02)
        bx.set_ylabel("belief in\nthe target", fontsize=8)
        bx.legend(fontsize=7, loc="upper left")
        heard = {j: tk for tk, _, _, j in said if j >= 0}
        named = set()
        for rel, i0, i1 in phrase_spans(final, phrases):
            if rel not in named and i1 - 1 in heard:  # when each relation's phrase was first complete
                named.add(rel)
                tk = heard[i1 - 1]
                bx.axvline(tk, color="tab:red", lw=0.6, alpha=0.6)
                bx.text(tk, 1.0, f" {rel}", color="tab:red", fontsize=7, va="top")
        bx.set_xlabel("time since the target was shown (s)")
    else:
        ax.set_xlabel("time since the target was shown (s)")
    fig.tight_layout()
    with atomic.replacing(path) as tmp:  # a reader finds the whole PNG or the old one
        fig.savefig(tmp)
    plt.close(fig)
    return path
