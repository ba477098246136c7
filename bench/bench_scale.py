"""The 10x study: leave-one-participant-out evaluation of 300 event-sampled
participants against the default 30, each run in a fresh process (wall, CPU, peak
memory), with joblib workers and on the dask backend (a 2-worker LocalCluster).

    PYTHONPATH=. python bench/bench_scale.py [--participants 300] [--jobs 2] [--skip-dask]

The 300-participant study is simulated once into $MRFETCH_CACHE (default
parameters, seed 0, ~30 s).  Baseline in the same run: the 30-participant default
study through the same code; the goal is a ratio of at most 10 (ten times the
folds, each fitted on ten times the data).
"""
from __future__ import annotations

import argparse
import shutil
import time
from dataclasses import replace
from pathlib import Path

from bench.measure import in_child, load
from demo.cache import cache_dir
from demo.default_data import default_dataset, fingerprint
from demo.participants.simulate import simulate_to
from demo.participants.simulation_config import SimulationConfig
from fusion.config import PAPER_MODELS, FilterConfig
from fusion.data.reader import read_dataset
from fusion.evaluation.folds import prepare
from fusion.evaluation.metrics import evaluate_results
from fusion.evaluation.runner import by_threshold, run_folds


def study(participants: int) -> Path:
    """The default event-sampled study with ``participants`` participants (seed 0)."""
    if participants == SimulationConfig().participants:
        return default_dataset("event")
    config = replace(SimulationConfig(), participants=participants)
    folder = cache_dir() / f"bench-scale-event-{participants}p-seed0-{fingerprint(config)}"
    if not folder.is_dir():
        part = folder.with_name(folder.name + ".part")  # renamed when complete
        shutil.rmtree(part, ignore_errors=True)
        simulate_to(part, config, 0)
        part.rename(folder)
    return folder


def evaluate(folder: str, jobs: int, backend: str = "loky", scheduler: str | None = None) -> dict:
    """read + prepare + all folds, as mrfetch evaluate; the phases' wall times and
    the first-attempt accuracies."""
    t0 = time.perf_counter()
    dataset = read_dataset(folder)
    t1 = time.perf_counter()
    prepared = prepare(dataset, FilterConfig(), jobs=jobs)
    t2 = time.perf_counter()
    results = run_folds(prepared, PAPER_MODELS, FilterConfig(), jobs=jobs, backend=backend, scheduler=scheduler,
                        progress=False)
    t3 = time.perf_counter()
    threshold = FilterConfig().threshold
    ev = evaluate_results(by_threshold(results, threshold), folder, threshold, PAPER_MODELS)
    accuracy = {m: round(ev.summaries[m]["first"].accuracy_mean, 2) for m in PAPER_MODELS}
    return {"participants": len(prepared.parts), "read": t1 - t0, "prepare": t2 - t1, "folds": t3 - t2,
            "accuracy": accuracy}


def _show(label: str, wall: float, cpu: float, peak: float, out: dict) -> None:
    print(f"  {label:<38} wall {wall:7.1f} s (read {out['read']:.1f}, prepare {out['prepare']:.1f}, "
          f"folds {out['folds']:.1f})  parent cpu {cpu:6.1f} s  peak {peak:5.0f} MB  first-attempt accuracy "
          f"{out['accuracy']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--participants", type=int, default=300)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--skip-dask", action="store_true")
    args = ap.parse_args()
    base, big = str(study(30)), str(study(args.participants))
    print(f"load average {load()} at the start")
    bw, bc, bp, b = in_child("bench.bench_scale:evaluate", base, args.jobs)
    _show(f"baseline: 30 participants, jobs={args.jobs}", bw, bc, bp, b)
    w, c, p, out = in_child("bench.bench_scale:evaluate", big, args.jobs)
    _show(f"{out['participants']} participants, jobs={args.jobs}", w, c, p, out)
    print(f"  ratio {w / bw:.1f}x the 30-participant time (goal <= 10x)")
    if not args.skip_dask:
        # The same two studies on the dask backend: its own baseline, since the cluster's
        # start and the scatter of the prepared data are a fixed cost of each run.
        sw, sc, sp, s30 = in_child("bench.bench_scale:evaluate", base, 2, "dask", "local")
        _show("baseline: 30 participants, dask LocalCluster x2", sw, sc, sp, s30)
        dw, dc, dp, d = in_child("bench.bench_scale:evaluate", big, 2, "dask", "local")
        _show(f"{d['participants']} participants, dask LocalCluster x2", dw, dc, dp, d)
        print(f"  ratio {dw / sw:.1f}x dask's 30-participant time ({dw / bw:.1f}x loky's); results equal to "
              f"loky's: {d['accuracy'] == out['accuracy'] and s30['accuracy'] == b['accuracy']}")
    print(f"load average {load()} at the end")


if __name__ == "__main__":
    main()
