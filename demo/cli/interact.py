"""``mrfetch interact [DATASET]``: the robot in the conversation.  The models are
fitted on DATASET (default: the default data) out of sample: each person is
served by models and a cost policy fitted on DATASET's other participants
(leave-one-participant-out, matched by participant_id; ``training`` in the JSON);
each of N people from a participant factory (``--person-model``, default the project's
simulated people) makes R requests live: filter -> commit -> plan -> preview ->
the person's reaction -> ... -> handover or give-up.  Prints per model the
success rate, the time to handover and what wrong guesses cost, with paired
one-tailed t-tests; optionally JSON, Markdown, a threshold sweep and the
cost-aware commit's comparison with the best fixed threshold.  docs/interactive.md
defines every number."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from demo.cli.args import (
    add_vocabulary_argument,
    jobs_arg,
    models_arg,
    non_negative_arg,
    person_model_arg,
    positive_arg,
    positive_float_arg,
    read_dataset_arg,
    seed_arg,
    threshold_arg,
)
from demo.loop import interactive_report as rep
from demo.loop.commit_policy import FORCED_AFTER_S, ThresholdPolicy
from demo.loop.cost_policy import fit_cost_policies_out_of_sample
from demo.loop.interactive import InteractConfig, ParticipantError
from demo.loop.fitting import fit_out_of_sample
from demo.loop.interactive_robot import RobotFactory
from demo.loop.interactive_session import DEFAULT_PERSON_MODEL, person_ids, run_people
from demo.loop.session_record import SessionRecorderFactory
from demo.loop.interactive_sweep import compare_policies, plot_sweep, sweep_table
from demo.participants.protocol import load_factory
from fusion.config import DEFAULT_THRESHOLD, MODELS, PAPER_MODELS, FilterConfig
from fusion.data import atomic
from fusion.evaluation.sweep import sweep_thresholds

POLICIES = ("threshold", "cost")
SWEEP_PNG = "interact_sweep.png"
SWEEP_JSON = "interact_sweep.json"
SWEEP_FROM = 0.2  # low enough that the best fixed threshold lies inside the sweep (docs/interactive.md)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", metavar="DATASET", nargs="?",
                        help="dataset the models are fitted on (all its participants); default: the default "
                             "simulated data (30 participants x 20 requests, seed 0), generated on first use")
    parser.add_argument("--participants", type=positive_arg, default=30, metavar="N",
                        help="people from the factory, indices 0..N-1 (default 30)")
    parser.add_argument("--requests", type=positive_arg, default=20, metavar="R",
                        help="requests per person and model (default 20)")
    parser.add_argument("--seed", type=seed_arg, default=0,
                        help="seed of the people (the factory's), of the temporal priors' fit and of the planner "
                             "(default 0)")
    parser.add_argument("--models", type=models_arg, default=PAPER_MODELS, metavar="LIST",
                        help=f"comma-separated models among {', '.join(MODELS)} (default "
                             f"{','.join(PAPER_MODELS)}; docs/model.md)")
    add_vocabulary_argument(parser)
    parser.add_argument("--policy", choices=POLICIES, default="threshold",
                        help="when to commit: the top belief reaches --threshold (default), or cost: a wrong guess's "
                             "cost against waiting's, learned from DATASET (docs/interactive.md)")
    parser.add_argument("--threshold", type=threshold_arg, default=DEFAULT_THRESHOLD,
                        help=f"voluntary decision threshold of the threshold policy (default {DEFAULT_THRESHOLD:g})")
    parser.add_argument("--forced-after", type=positive_float_arg, default=FORCED_AFTER_S, metavar="S",
                        help=f"forced decision after S s of the person's silence (default {FORCED_AFTER_S:g})")
    parser.add_argument("--person-model", type=person_model_arg, default=None, metavar="MODULE:FUNCTION",
                        help=f"participant factory make_participant(index, seed) (default {DEFAULT_PERSON_MODEL})")
    parser.add_argument("--jobs", type=jobs_arg, default=1, metavar="J",
                        help="people in parallel (joblib workers; -1 = all cores; default 1)")
    parser.add_argument("--json", metavar="OUT", type=Path, help="also write the results as JSON to OUT")
    parser.add_argument("--markdown", metavar="OUT", type=Path, help="also write the tables as Markdown to OUT")
    parser.add_argument("--renders", metavar="DIR", type=Path,
                        help="render every preview (first-person PNG) into DIR/MODEL and record each person's "
                             "session for mrfetch view in DIR/MODEL/PARTICIPANT (slow: planning and rendering per "
                             "commit); without it only planning and motion timing")
    parser.add_argument("--sweep", action="store_true",
                        help=f"also run the threshold policy at thresholds {SWEEP_FROM:g}..0.99 and plot success rate and time "
                             f"to handover against the threshold (OUT DIR/{SWEEP_PNG}, {SWEEP_JSON}); with "
                             "--policy cost, compare it with the best fixed threshold")
    parser.add_argument("--sweep-step", type=float, default=0.05, metavar="STEP",
                        help="threshold step of the sweep (default 0.05; 0.99 is always included)")
    parser.add_argument("--sweep-from", type=float, default=SWEEP_FROM, metavar="T",
                        help=f"lowest threshold of the sweep (default {SWEEP_FROM:g})")
    parser.add_argument("--out", metavar="DIR", type=Path, default=Path("renders"),
                        help="folder for the sweep's plot and table (default renders/)")
    parser.add_argument("--planning-time", type=non_negative_arg, default=None, metavar="S",
                        help="robot time counted for planning a pick (default: as measured when first planned)")
    parser.add_argument("--no-cache", action="store_true",
                        help="refit the models and replan the picks instead of reusing the cached ones")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def _error(msg: str) -> int:
    print(f"mrfetch interact: error: {msg}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    person_model = args.person_model or DEFAULT_PERSON_MODEL
    try:
        load_factory(person_model)
    except ValueError as exc:
        return _error(str(exc))
    thresholds = []
    if args.sweep:
        try:
            thresholds = sweep_thresholds(start=args.sweep_from, step=args.sweep_step)
        except ValueError as exc:
            return _error(f"--sweep-from/--sweep-step: {exc}")
    dataset = read_dataset_arg(args.dataset, "interact")
    if dataset is None:
        return 2
    folder = Path(dataset.source)
    progress = False if args.quiet else None
    say = (lambda s: None) if args.quiet else (lambda s: print(f"  {s}", file=sys.stderr, flush=True))
    fconfig = FilterConfig(threshold=args.threshold)
    try:
        ids = person_ids(person_model, args.participants, args.seed)
    except ParticipantError as exc:
        return _error(str(exc))
    # Out of sample: nobody is served by models or a cost policy fitted on a recording of them.
    served = fit_out_of_sample(dataset, args.models, ids, fconfig, seed=args.seed, cache=not args.no_cache,
                               progress=say, vocabulary=args.vocabulary, jobs=args.jobs)
    t1 = time.perf_counter()
    config = InteractConfig(forced_after_s=args.forced_after, seed=args.seed, planning_time_s=args.planning_time)
    if args.policy == "cost":
        served.cost = fit_cost_policies_out_of_sample(dataset, served, fconfig, cache=not args.no_cache,
                                                      vocabulary=args.vocabulary, jobs=args.jobs)
        policies = served.cost_policies()
        say(f"learned the cost-aware commit for {len(set(map(id, served.cost.values())))} folds")
    else:
        policies = {m: ThresholdPolicy(args.threshold) for m in args.models}
    robot_for = RobotFactory(args.renders, threshold=args.threshold) if args.renders else None
    # what mrfetch view replays: each person's rows, beliefs and attempts (demo/loop/session_record.py)
    record_for = (SessionRecorderFactory(args.renders, args.threshold, robot_for.config,
                                         {"interactive": {"person_model": person_model, "seed": args.seed,
                                                          "forced_after_s": args.forced_after}}, seed=args.seed)
                  if args.renders else None)
    common = dict(jobs=args.jobs, progress=progress, config=config, filter_config=fconfig,
                  cache=not args.no_cache, robot_for=robot_for, vocabulary=args.vocabulary, record_for=record_for)
    try:
        runs = run_people(person_model, args.participants, args.seed, served, args.requests, policies, **common)
    except ParticipantError as exc:
        return _error(str(exc))
    t2 = time.perf_counter()
    first = policies[ids[0]] if args.policy == "cost" else policies
    setting = {**first[args.models[0]].describe(), "forced_after_s": args.forced_after,
               "answer_grace_s": config.answer_grace_s}
    extra = {"dataset": str(folder), "person_model": person_model, "timing_s": {"fit": t1 - t0, "people": t2 - t1},
             "training": served.training}
    if args.policy == "cost":
        # per fold its learned constants; the calibration curve q(p) of the first person's fold
        extra["cost_policy"] = {pid: {m: {k: v for k, v in p.describe().items() if k != "q"} for m, p in pols.items()}
                                for pid, pols in served.cost.items()}
        extra["cost_policy_q"] = {ids[0]: {m: p.describe()["q"] for m, p in served.cost[ids[0]].items()}}
    doc = rep.report(runs, args.models, seed=args.seed, policy=setting, threshold=args.threshold, extra=extra)

    if args.sweep:
        sweep_common = {**common, "robot_for": None, "record_for": None}
        sweep_runs = {}
        for th in thresholds:
            if th == args.threshold and args.policy == "threshold":
                sweep_runs[th] = runs
                continue
            pol = {m: ThresholdPolicy(th) for m in args.models}
            sweep_runs[th] = run_people(person_model, args.participants, args.seed, served, args.requests, pol,
                                        **sweep_common)
        table = sweep_table(sweep_runs, args.models)
        doc["sweep"] = table
        if args.policy == "cost":
            doc["policy_comparison"] = compare_policies(runs, sweep_runs, table, args.models)
        png = args.out / SWEEP_PNG
        args.out.mkdir(parents=True, exist_ok=True)
        plot_sweep(table, png, mark=args.threshold if args.policy == "threshold" else None,
                   cost=doc["models"] if args.policy == "cost" else None,
                   title=f"interactive threshold sweep, {args.participants} people x {args.requests} requests")
        atomic.write_text(args.out / SWEEP_JSON, rep.json_text(table))
    t3 = time.perf_counter()
    doc["timing_s"]["sweep"] = t3 - t2

    sys.stdout.write(rep.text_report(doc))
    if "policy_comparison" in doc:
        sys.stdout.write(rep.comparison_text(doc["policy_comparison"]))
    n_req = args.participants * args.requests * len(args.models)
    print(f"\ntime: fit {t1 - t0:.1f} s, {n_req} live requests {t2 - t1:.1f} s (jobs={args.jobs})"
          + (f", sweep of {len(thresholds)} thresholds {t3 - t2:.1f} s" if args.sweep else ""))
    if args.sweep:
        print(f"sweep: {args.out / SWEEP_PNG}, {args.out / SWEEP_JSON}")
    if args.renders:
        print(f"previews: {args.renders}/; sessions for mrfetch view: {args.renders}/MODEL/PARTICIPANT")
    for path, text in ((args.markdown, rep.markdown_report(doc)), (args.json, rep.json_text(doc))):
        if path is not None:
            atomic.write_text(path, text)
            print(f"wrote {path}")
    return 0
