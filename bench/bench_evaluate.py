"""Full leave-one-participant-out evaluation (3 models x 2 protocols x all folds)
on the default simulated dataset, with wall time per phase.

    python bench/bench_evaluate.py               # event-sampled default dataset
    python bench/bench_evaluate.py --hz60        # the 60 Hz one
    python bench/bench_evaluate.py --dataset DIR --jobs 2 --baseline-folds 2

Phases: read, prepare (calibration + features, fold-independent; in ``--jobs``
workers), folds (model fitting + replay of every held-out participant).  Each
phase prints its wall time and its CPU time (this process, and the worker
processes that have finished: loky's live on, so their share shows only in the
wall time).  Baseline in the same process: the whole run again with jobs=1
(``--serial-baseline``), or ``--baseline-folds`` folds run serially, their
per-fold time against the parallel run's; their results must be identical.  One
fold is also split into model fitting (fold_batches) and replay to show where the
time goes.
"""
from __future__ import annotations

import argparse
import os
import pickle
import resource
import time
import warnings

import numpy as np
from threadpoolctl import threadpool_limits

from fusion.config import PAPER_MODELS, FilterConfig
from fusion.data.reader import read_dataset
from fusion.evaluation.folds import fold_batches, prepare
from fusion.evaluation.metrics import evaluate_results
from fusion.evaluation.report import text_report
from fusion.evaluation.runner import by_threshold, run_folds
from fusion.filter.replay import replay


def _cpu() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    return own.ru_utime + own.ru_stime


def _same(a, b) -> bool:
    return all(np.array_equal(a[p][m][t].attempts[k], b[p][m][t].attempts[k])
               for p in a for m in a[p] for t in a[p][m] for k in a[p][m][t].attempts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", help="dataset folder (default: the default simulated dataset)")
    ap.add_argument("--hz60", action="store_true", help="use the default 60 Hz dataset")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="workers of the full run (default: cores)")
    ap.add_argument("--baseline-folds", type=int, default=2, help="folds run serially as the baseline (0: none)")
    ap.add_argument("--serial-baseline", action="store_true",
                    help="also prepare and run every fold with jobs=1 (the baseline of --jobs N)")
    ap.add_argument("--quiet-warnings", action="store_true", help="hide the models' warnings")
    args = ap.parse_args()
    if args.quiet_warnings:
        warnings.simplefilter("ignore")

    t = time.perf_counter()
    if args.dataset:
        folder = args.dataset
    else:
        from demo.default_data import default_dataset

        folder = default_dataset("60" if args.hz60 else "event")
    t_data = time.perf_counter() - t
    t, c = time.perf_counter(), _cpu()
    dataset = read_dataset(folder)
    t_read, c_read = time.perf_counter() - t, _cpu() - c
    n_rows = len(dataset.datapoints)
    t, c = time.perf_counter(), _cpu()
    prepared = prepare(dataset, FilterConfig(), jobs=args.jobs)
    t_prep, c_prep = time.perf_counter() - t, _cpu() - c
    n = len(prepared.parts)
    print(f"dataset {folder}: {n} participants, {n_rows} rows; cpu count {os.cpu_count()}, "
          f"load average {'/'.join(f'{v:.1f}' for v in os.getloadavg())}")
    print(f"  find/generate dataset {t_data:7.2f} s")
    print(f"  read                  {t_read:7.2f} s  (cpu {c_read:.2f} s)")
    print(f"  prepare (jobs={args.jobs})      {t_prep:7.2f} s  (cpu here {c_prep:.2f} s)")
    t = time.perf_counter()
    size = len(pickle.dumps(prepared, protocol=pickle.HIGHEST_PROTOCOL))
    print(f"  pickled prepared data {size / 1e6:7.1f} MB in {time.perf_counter() - t:.2f} s (sent to each worker)")

    # Where one fold's time goes (fold 0, this process, single-threaded BLAS as in the runner).
    with threadpool_limits(1, "blas"):
        t = time.perf_counter()
        batches = fold_batches(prepared, 0, PAPER_MODELS, FilterConfig())
        t_fit = time.perf_counter() - t
        t = time.perf_counter()
        for b in batches.values():
            replay(b, 0.85)
        t_replay = time.perf_counter() - t
    print(f"  one fold: model fitting {t_fit:.2f} s, replay of 3 models {t_replay:.3f} s "
          f"({100 * t_fit / (t_fit + t_replay):.0f}% fitting)")

    t, c = time.perf_counter(), _cpu()
    full = run_folds(prepared, PAPER_MODELS, jobs=args.jobs, progress=None)
    t_folds, c_folds = time.perf_counter() - t, _cpu() - c
    ev = evaluate_results(by_threshold(full, 0.85), str(folder), 0.85, PAPER_MODELS)
    print(f"  folds (jobs={args.jobs})     {t_folds:7.2f} s  ({t_folds / n:.2f} s per fold; cpu here {c_folds:.2f} s)")
    print(f"  total read+prepare+folds {t_read + t_prep + t_folds:7.2f} s")
    if args.serial_baseline and args.jobs != 1:
        t = time.perf_counter()
        prepare(dataset, FilterConfig(), jobs=1)
        t_sprep = time.perf_counter() - t
        t = time.perf_counter()
        serial = run_folds(prepared, PAPER_MODELS, jobs=1, progress=None)
        t_sfolds = time.perf_counter() - t
        print(f"  baseline jobs=1: prepare {t_sprep:.2f} s, folds {t_sfolds:.2f} s; jobs={args.jobs} speed-up "
              f"x{(t_sprep + t_sfolds) / (t_prep + t_folds):.2f} (prepare x{t_sprep / t_prep:.2f}, folds "
              f"x{t_sfolds / t_folds:.2f}); identical results: {_same(serial, full)}")

    if args.baseline_folds > 0:
        k = min(args.baseline_folds, n)
        t = time.perf_counter()
        base = run_folds(prepared, PAPER_MODELS, jobs=1, folds=range(k), progress=None)
        t_base = time.perf_counter() - t
        sub = {p: full[p] for p in base}
        print(f"  baseline: {k} folds serially {t_base:.2f} s ({t_base / k:.2f} s per fold); "
              f"jobs={args.jobs} per-fold speed-up x{(t_base / k) / (t_folds / n):.2f}; "
              f"identical results: {_same(base, sub)}")
    print()
    print(text_report(ev))


if __name__ == "__main__":
    main()
