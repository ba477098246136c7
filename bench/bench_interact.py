"""Benchmark of ``mrfetch interact``: N people x R requests x the three models, no
renders, against ``mrfetch evaluate`` on the same number of requests, in the same
process (docs/benchmarks.md).

    PYTHONPATH=. python bench/bench_interact.py [--participants 30] [--requests 20] [--seed 0] [--jobs 2] [--cold]

Timed: reading the default data, fitting the models out of sample (a fold per person,
as ``interact`` does: fit_out_of_sample), and the live
requests (people in parallel, ``--jobs``); ``--cold`` fits and plans everything
afresh (no model or pick-cost cache), otherwise the caches of an earlier run are
used, as a second ``mrfetch interact`` would.  ``--seed S``: the people of seed S
(``mrfetch interact --seed S``: their factory's seed, the temporal priors' and the
planner's), served by the default data's folds.  The baseline is the evaluation's
leave-one-participant-out replay of the same dataset (prepare + folds, same jobs),
which replays ``participants x requests x 3`` recorded requests.  CPU time is the
sum over people of each one's process time (the work, whatever the load); the load
average is printed before and after.
"""
from __future__ import annotations

import argparse
import os
import time

from demo.default_data import default_dataset
from demo.loop.commit_policy import ThresholdPolicy
from demo.loop.interactive import InteractConfig
from demo.loop.interactive_report import model_summary, per_model
from demo.loop.interactive_session import DEFAULT_PERSON_MODEL, person_ids, run_people
from demo.loop.fitting import fit_out_of_sample
from fusion.config import PAPER_MODELS, FilterConfig
from fusion.data.reader import read_dataset
from fusion.evaluation.folds import prepare
from fusion.evaluation.runner import run_folds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--participants", type=int, default=30)
    ap.add_argument("--requests", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0, help="seed of the people, the priors' fit and the planner")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--cold", action="store_true", help="no model or pick-cost cache")
    ap.add_argument("--skip-baseline", action="store_true")
    args = ap.parse_args()
    load0 = os.getloadavg()
    cache = not args.cold

    t0 = time.perf_counter()
    dataset = read_dataset(default_dataset("event"))
    t1 = time.perf_counter()
    fitted = fit_out_of_sample(dataset, PAPER_MODELS, person_ids(DEFAULT_PERSON_MODEL, args.participants, args.seed),
                               FilterConfig(), seed=args.seed, cache=cache, jobs=args.jobs)
    t2 = time.perf_counter()
    policies = {m: ThresholdPolicy() for m in PAPER_MODELS}
    runs = run_people(DEFAULT_PERSON_MODEL, args.participants, args.seed, fitted, args.requests, policies,
                      jobs=args.jobs, progress=False, cache=cache, config=InteractConfig(seed=args.seed))
    t3 = time.perf_counter()
    n = args.participants * args.requests * len(PAPER_MODELS)
    rows = sum(sum(r.rows.values()) for r in runs)
    cpu = sum(r.cpu_s for r in runs)
    print(f"interact: {args.participants} people x {args.requests} requests x {len(PAPER_MODELS)} models = {n} live "
          f"requests{f' (people of seed {args.seed})' if args.seed else ''}, {rows} rows, jobs={args.jobs}, "
          f"{'cold' if args.cold else 'warm'} caches "
          f"({sum(r.planned for r in runs)} picks planned)")
    print(f"  read {t1 - t0:.1f} s, fit {t2 - t1:.1f} s, live requests {t3 - t2:.1f} s wall "
          f"({cpu:.1f} s CPU over people, {1e3 * cpu / rows:.2f} ms per row); total {t3 - t0:.1f} s (goal 60 s)")
    people = per_model(runs, PAPER_MODELS)
    for m in PAPER_MODELS:
        s = model_summary(people[m])
        print(f"  {m:9s} success {100 * s['success_rate']:.1f}%, time to handover {s['time_to_handover_mean']:.2f} s")

    if not args.skip_baseline:
        sub = dataset.subset(dataset.participants[: args.participants])
        t4 = time.perf_counter()
        prepared = prepare(sub, FilterConfig())
        run_folds(prepared, PAPER_MODELS, FilterConfig(), jobs=args.jobs, progress=False)
        t5 = time.perf_counter()
        print(f"baseline: evaluate (prepare + {len(prepared.parts)} folds) replaying "
              f"{sum(len(p.onset) for p in prepared.parts) * len(PAPER_MODELS)} recorded requests: {t5 - t4:.1f} s")
        print(f"ratio interact / evaluate: live requests {(t3 - t2) / (t5 - t4):.2f}, "
              f"read + fit + live {(t3 - t0) / (t5 - t4):.2f}")
    print(f"load average before {load0[0]:.2f}, after {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
