"""What limits BF+TP+SL's first-attempt gain: per request, whether BF+TP already gets
it right and whether the person's first round carries a spatial phrase that is true
of the target at all (an upper bound of what spatial language can add).

    PYTHONPATH=. python docs/results/spatial_bound.py DIR [DIR ...] [--jobs 1] [--json OUT]

DIR: studies simulated with ``mrfetch simulate DIR --seed S --spatial-share 0.5``.
For each it runs the leave-one-participant-out folds of BF+TP and BF+TP+SL
(``fusion.evaluation.runner.run_folds``, the folds of ``mrfetch evaluate``) and
classifies each request by its first round's words (the utterances of round 0 in
the study's truth.json; the first attempt is decided on them):

* ``none``: no spatial phrase;
* ``untrue``: a phrase, but no relation it says is true of the target (today's
  unrelated phrases that happen to be false, and the wrong side);
* ``narrows``: a relation true of the target that is also true of another object
  the person's attribute words allow (``demo.participants.utterances.true_relations``,
  the simulator's own notion of true);
* ``singles out``: a relation true of the target and of no other allowed object.

A request BF+TP gets wrong can only be won where the phrase is true: the share of
requests that are BF+TP-wrong and ``narrows`` or ``singles out`` bounds the gain.
"""
from __future__ import annotations

import argparse
import json
import warnings
from collections import Counter
from pathlib import Path

import numpy as np

from demo.participants.utterances import true_relations
from fusion.config import FilterConfig
from fusion.data.reader import read_dataset
from fusion.data.atomic import write_text
from fusion.evaluation.folds import prepare
from fusion.evaluation.runner import by_threshold, run_folds
from fusion.filter.keywords import KeywordClassifier
from fusion.filter.spatial_language import own_words, phrase_spans, phrase_table
from fusion.filter.vocabulary import ATTRIBUTE_KINDS, DEFAULT_VOCABULARY
from fusion.temporal.tp_model import TemporalPriorWarning

MODELS = ("bf+tp", "bf+tp+sl")
CLASSES = ("none", "untrue", "narrows", "singles out")
PHRASES = phrase_table(DEFAULT_VOCABULARY.spatial)


def phrase_class(text: str, rows: list[dict], target: int, previous: int | None) -> str:
    """The class (CLASSES) of a first round's words ``text`` for the ``target``
    (an index into the scene's ``rows``)."""
    words = text.split()
    said = {rel for rel, _, _ in phrase_spans(words, PHRASES)}
    if not said:
        return "none"
    scene = {k: sorted({r[k] for r in rows}) for k in ATTRIBUTE_KINDS}
    lookup = KeywordClassifier(scene).lookup_table()
    kinds = {lookup[w][1] for w in own_words(words, PHRASES) if w in lookup}
    true = true_relations(rows, target, previous, kinds)
    true = set(true["relative"]) | set(true["absolute"])
    hit = said & true
    if not hit:
        return "untrue"
    allowed = [i for i, r in enumerate(rows) if i != target and all(r[k] == rows[target][k] for k in kinds)]
    for i in allowed:
        other = true_relations(rows, i, previous, kinds)
        if hit & (set(other["relative"]) | set(other["absolute"])):
            return "narrows"
    return "singles out"


def study(folder: Path, jobs: int) -> dict:
    ds = read_dataset(folder)
    truth = json.loads((folder / "truth.json").read_text())
    prep = prepare(ds, FilterConfig(), jobs=jobs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TemporalPriorWarning)
        results = by_threshold(run_folds(prep, MODELS, FilterConfig(), jobs=jobs), FilterConfig().threshold)
    table = Counter()
    for part in prep.parts:
        pid = part.participant_id
        objs = ds.objects_of(pid)
        rows = [objs.row(i) for i in range(part.n_objects)]
        requests = truth["participants"][pid]["requests"]
        first = {m: results[pid][m].first_correct for m in MODELS}
        for r, req in enumerate(requests):
            text = " ".join(u["text"] for u in req["utterances"] if u.get("round", 0) == 0 and u["kind"] == "request")
            cls = phrase_class(text, rows, int(part.target[r]), None if r == 0 else int(part.target[r - 1]))
            table[(cls, bool(first["bf+tp"][r]), bool(first["bf+tp+sl"][r]))] += 1
    return {"dataset": str(folder), "counts": [{"class": c, "bf+tp": a, "bf+tp+sl": b, "n": n}
                                               for (c, a, b), n in sorted(table.items())]}


def summary(studies: list[dict]) -> str:
    """A Markdown table over all studies: per class, requests, BF+TP right, and what
    BF+TP+SL won and lost."""
    total = Counter()
    for s in studies:
        for e in s["counts"]:
            total[(e["class"], e["bf+tp"], e["bf+tp+sl"])] += e["n"]
    n = sum(total.values())
    out = ["| first round's spatial phrase | requests | BF+TP right | BF+TP wrong (most that can be won) "
           "| BF+TP+SL won | BF+TP+SL lost | net |", "|:--|--:|--:|--:|--:|--:|--:|"]
    for c in CLASSES + ("all",):
        keep = {k: v for k, v in total.items() if c == "all" or k[0] == c}
        req = sum(keep.values())
        right = sum(v for k, v in keep.items() if k[1])
        won = sum(v for k, v in keep.items() if not k[1] and k[2])
        lost = sum(v for k, v in keep.items() if k[1] and not k[2])
        out.append(f"| {c} | {req} ({100 * req / n:.1f}%) | {right} | {req - right} ({100 * (req - right) / n:.1f}%) "
                   f"| {won} | {lost} | {100 * (won - lost) / n:+.2f} points |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    studies = [study(f, args.jobs) for f in args.folders]
    text = summary(studies)
    print(text)
    if args.json:
        write_text(args.json, json.dumps({"studies": studies, "table": text}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
