"""``mrfetch evaluate [DATASET]``: leave-one-participant-out evaluation of BF,
BF+TP and BF+TP+OA, printed in the shape of the paper's Tables 1 and 2 with the
paired one-tailed t-tests; optionally Markdown, JSON and a threshold sweep plot.
docs/evaluation.md defines every number."""
from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

from demo.cli.args import add_vocabulary_argument, jobs_arg, models_arg, read_dataset_arg, seed_arg, threshold_arg
from demo.loop.robot_cost import ROBOT_PNG, evaluate_with_robot, format_table, plot_robot_costs
from fusion.config import MODELS, PAPER_MODELS, FilterConfig
from fusion.data import atomic
from fusion.evaluation.folds import prepare
from fusion.evaluation.metrics import evaluate_results
from fusion.evaluation.report import json_text, markdown_report, text_report
from fusion.evaluation.runner import BACKENDS, LOCAL_SCHEDULER, by_threshold, run_folds
from fusion.evaluation.sweep import plot_sweep, sweep_table, sweep_thresholds

SWEEP_PNG = "sweep.png"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = FilterConfig()
    parser.add_argument("dataset", metavar="DATASET", nargs="?",
                        help="dataset folder (mrfetch-dataset/1); default: the default simulated event-sampled "
                             "dataset (30 participants x 20 requests, seed 0), generated on first use")
    parser.add_argument("--models", type=models_arg, default=PAPER_MODELS, metavar="LIST",
                        help=f"comma-separated models among {', '.join(MODELS)} (default {','.join(PAPER_MODELS)}; "
                             "bf+tp+oa* chooses its online adaptation by leave-one-participant-out inside each "
                             "training fold, one more fit per training participant: about 20x the time)")
    parser.add_argument("--threshold", type=threshold_arg, default=d.threshold,
                        help=f"voluntary decision threshold (default {d.threshold:g}, the paper's)")
    parser.add_argument("--jobs", type=jobs_arg, default=1, metavar="N",
                        help="folds in parallel (joblib workers; -1 = all cores; default 1)")
    parser.add_argument("--backend", choices=BACKENDS, default="loky",
                        help="loky: local processes (default); dask: a dask.distributed cluster (--scheduler)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help=f"dask scheduler address, e.g. tcp://host:8786, or {LOCAL_SCHEDULER!r} to start a "
                             "LocalCluster of --jobs workers")
    parser.add_argument("--seed", type=seed_arg, default=0, help="random_state of the GMM fits (default 0)")
    parser.add_argument("--json", metavar="OUT", type=Path, help="also write the results as JSON to OUT")
    parser.add_argument("--markdown", metavar="OUT", type=Path, help="also write the tables as Markdown to OUT")
    parser.add_argument("--sweep", action="store_true",
                        help="also sweep the threshold from 0.5 to 0.99 and plot accuracy against time "
                             f"(OUT DIR/{SWEEP_PNG})")
    parser.add_argument("--sweep-step", type=float, default=0.01, metavar="STEP",
                        help="threshold step of the sweep (default 0.01)")
    parser.add_argument("--out", metavar="DIR", type=Path, default=Path("renders"),
                        help="folder for the sweep plot (default renders/)")
    parser.add_argument("--with-robot", action="store_true",
                        help="also cost every guess in robot motion (OMPL pick plans in PyBullet): attempts, "
                             "robot time and end-effector distance on wrong guesses, total robot time per "
                             "request, against the plain evaluation (plot: OUT DIR/robot_cost.png)")
    add_vocabulary_argument(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def _error(msg: str) -> int:
    print(f"mrfetch evaluate: error: {msg}", file=sys.stderr)
    return 2


def _short_warning(message, category, filename, lineno, line=None) -> str:
    return f"mrfetch evaluate: {category.__name__}: {message}\n"


def run(args: argparse.Namespace) -> int:
    # Fold warnings arrive re-raised by the runner; the source line would only
    # point at this module, so print them as one line each.
    saved = warnings.formatwarning
    warnings.formatwarning = _short_warning
    try:
        return _run(args)
    finally:
        warnings.formatwarning = saved


def _run(args: argparse.Namespace) -> int:
    if args.backend == "dask" and not args.scheduler:
        return _error(f"--backend dask needs --scheduler ADDRESS (or --scheduler {LOCAL_SCHEDULER})")
    if args.scheduler and args.backend != "dask":
        return _error("--scheduler is only used with --backend dask")
    thresholds = [args.threshold]
    if args.sweep:
        try:
            sweep = sweep_thresholds(step=args.sweep_step)
        except ValueError as exc:
            return _error(f"--sweep-step: {exc}")
        thresholds = sorted(set(sweep) | {args.threshold})
    config = FilterConfig(threshold=args.threshold)
    progress = None if not args.quiet else False

    dataset = read_dataset_arg(args.dataset, "evaluate")
    if dataset is None:
        return 2
    folder = Path(dataset.source)
    if len(dataset.participants) < 2:
        return _error(f"{folder}: leave-one-participant-out needs at least two participants, "
                      f"found {len(dataset.participants)}")

    t0 = time.perf_counter()
    prepared = prepare(dataset, config, progress=(progress is None and sys.stderr.isatty()), jobs=args.jobs,
                       vocabulary=args.vocabulary)
    t1 = time.perf_counter()
    # --with-robot (robot cost of a wrong guess) plugs in here as busy_time_for.
    results = run_folds(prepared, args.models, config, thresholds, jobs=args.jobs, backend=args.backend,
                        scheduler=args.scheduler, seed=args.seed, progress=progress, busy_time_for=None)
    t2 = time.perf_counter()

    extra = {"n_participants": len(prepared.parts), "seed": args.seed,
             "config": config.record(args.models)}
    sweep_doc = None
    if args.sweep:
        sweep_doc = sweep_table(results, thresholds, str(folder))
        args.out.mkdir(parents=True, exist_ok=True)
        png = args.out / SWEEP_PNG
        plot_sweep(sweep_doc, png, mark=args.threshold, title=f"threshold sweep, {folder.name}")
        extra["sweep"] = sweep_doc
    ev = evaluate_results(by_threshold(results, args.threshold), str(folder), args.threshold, args.models, extra)

    sys.stdout.write(text_report(ev))
    print(f"\ntime: prepare {t1 - t0:.1f} s, {len(prepared.parts)} folds {t2 - t1:.1f} s "
          f"(jobs={args.jobs}, backend={args.backend}, {len(thresholds)} threshold(s))")
    if args.sweep:
        print(f"sweep plot: {png}")
    if args.with_robot:
        rob = evaluate_with_robot(dataset, prepared, args.models, config, jobs=args.jobs, seed=args.seed,
                                  progress=progress, plain_results=results, backend=args.backend,
                                  scheduler=args.scheduler)
        print("\nAttempts against motion cost (multiple-attempt protocol; plain = guesses cost nothing, "
              "robot = each guess blocks new decisions while the robot plans and previews it)")
        print(format_table(rob))
        args.out.mkdir(parents=True, exist_ok=True)
        print(f"robot cost plot: {plot_robot_costs(rob, args.out / ROBOT_PNG)}")
        ev.extra["robot"] = rob
    for path, text in ((args.markdown, markdown_report), (args.json, json_text)):
        if path is not None:
            atomic.write_text(path, text(ev))  # a reader finds the whole file or the old one
            print(f"wrote {path}")
    return 0
