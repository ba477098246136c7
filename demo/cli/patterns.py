"""``mrfetch patterns DATASET``: the temporal patterns of the priors, a request
timeline (the paper's Figure 3) and, with --persons, person dependence (Q3)."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from demo.cli.args import add_vocabulary_argument, models_arg, read_dataset_arg
from fusion.config import FilterConfig
from fusion.data import atomic
from fusion.evaluation.folds import fold_batches, prepare
from fusion.evaluation.report import MODEL_NAMES
from fusion.filter.replay import replay
from fusion.temporal.features import recognition_delay
from fusion.temporal.patterns import describe_patterns, person_report, plot_timeline, population_priors


def add_arguments(p):
    p.add_argument("dataset", help="dataset folder (mrfetch-dataset/1)")
    p.add_argument("--participant", help="participant of the timeline (default: the first)")
    p.add_argument("--request", type=int, default=None, help="request_id of the timeline (default: the first)")
    p.add_argument("--out", default="renders", help="folder for the timeline PNG (default: renders/)")
    p.add_argument("--persons", action="store_true", help="also report each person's adapted lags (Q3)")
    p.add_argument("--json", dest="json_out", help="write patterns (and persons) as JSON here")
    p.add_argument("--beliefs", type=models_arg, default=None, metavar="LIST",
                   help="also plot the belief in the target under these models (comma-separated, e.g. "
                        "bf+tp,bf+tp+sl), fitted without the participant as in the evaluation's fold")
    add_vocabulary_argument(p)


def run(args) -> int:
    ds = read_dataset_arg(args.dataset, "patterns")
    if ds is None:
        return 2
    prep = prepare(ds, progress=sys.stderr.isatty(), vocabulary=args.vocabulary)
    tp = population_priors(prep)
    delay = recognition_delay(prep.parts)
    pats = describe_patterns(tp, delay)
    print(f"Temporal priors fitted on {len(prep.parts)} participants; recognition delay "
          f"(speech onset -> first recognised word, median) {delay:.2f} s.")
    for name, g in tp.gmms_.items():
        bic = ", ".join(f"{k}: {v:.0f}" for k, v in sorted(g.bic_.items()))
        n_int, n_acc = tp.n_samples_[name]
        print(f"  {name}: {g.n_components_} component(s) by BIC ({bic}); {n_int} intentional, {n_acc} accidental vectors")
    print("Patterns (densest GMM regions; word lags relative to when the word was spoken):")
    for p in pats:
        print(f"  - {p.sentence()}")
    if not pats:
        print("  (none: no speech-event type had enough training vectors for a prior; see the warnings above)")
    pid = args.participant or prep.participants[0]
    if pid not in prep.participants:
        print(f"mrfetch patterns: no participant {pid!r} in {args.dataset}", file=sys.stderr)
        return 2
    i = prep.participants.index(pid)
    part, feat = prep.parts[i], prep.feats[i]
    if args.request is None:
        r = 0
    else:
        hits = np.flatnonzero(part.request_ids == args.request)
        if not hits.size:
            print(f"mrfetch patterns: participant {pid!r} has no request {args.request}", file=sys.stderr)
            return 2
        r = int(hits[0])
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    beliefs = None
    if args.beliefs:
        beliefs = {}
        for model, batch in fold_batches(prep, i, args.beliefs, FilterConfig()).items():
            _, b = replay(batch, threshold=2.0, record_beliefs=True)  # no decision: the belief as it evolves
            a, e = batch.offsets[r], batch.offsets[r + 1]
            beliefs[MODEL_NAMES.get(model, model)] = b[a:e, batch.target[r]]
    png = plot_timeline(part, feat, r, tp, delay, out / f"timeline_{pid}_r{int(part.request_ids[r])}.png", pats,
                        vocabulary=args.vocabulary, beliefs=beliefs)
    print(f"Timeline of participant {pid}, request {int(part.request_ids[r])}: {png}")
    doc = {"dataset": str(args.dataset), "recognition_delay_s": delay,
           "components": {n: int(g.n_components_) for n, g in tp.gmms_.items()},
           "bic": {n: {str(k): float(v) for k, v in g.bic_.items()} for n, g in tp.gmms_.items()},
           "patterns": [p.to_dict() for p in pats], "timeline_png": str(png)}
    if args.persons:
        rows = person_report(prep, tp, delay)
        doc["persons"] = rows
        print("Person dependence (densest component, MAP-adapted to all of a person's requests, r="
              f"{tp.config.relevance:g}):")
        print(f"  {'participant':12} {'event':10} {'modality':8} {'population':>10} {'adapted':>8} {'shift':>7} {'n':>4}")
        for row in rows:
            print(f"  {row['participant_id']:12} {row['event']:10} {row['modality']:8} "
                  f"{row['population_lag_s']:10.2f} {row['adapted_lag_s']:8.2f} {row['shift_s']:7.2f} {row['n_samples']:4d}")
        shifts = np.array([row["shift_s"] for row in rows])
        print(f"  mean |shift| {np.nanmean(np.abs(shifts)):.2f} s over {len(rows)} person-patterns")
    if args.json_out:
        atomic.write_text(args.json_out, json.dumps(doc, indent=2))
        print(f"JSON: {args.json_out}")
    return 0
