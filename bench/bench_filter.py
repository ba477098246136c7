"""Filter throughput: the batched replay (compiled where numba is installed, and its
numpy loop) against a per-row reference built on filterpy.discrete_bayes.update
(tests/fusion/filter_reference.py), on the default simulated dataset (16 objects,
all modalities), plus the latency of the live BeliefFilter.step against the same
filter stepping with the reference's per-row step.

    PYTHONPATH=. python bench/bench_filter.py [DATASET] [--hz60]

Prints datapoints/s of each, their ratios, and the step latencies; CPU time
(time.process_time, this process only) beside wall time: on a shared 2-core machine
the wall clock mostly measures the neighbours.  With numba it also times the
kernel's cold start in fresh processes: compiling into an empty cache, then loading
from it.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from threadpoolctl import threadpool_limits

from bench.measure import load
from demo.default_data import default_dataset
from fusion.data.reader import read_dataset
from fusion.evaluation.folds import prepare
from fusion.filter import replay_kernel
from fusion.filter.belief_filter import BeliefFilter
from fusion.filter.bf_model import BFModel
from fusion.filter.calibration import Calibration
from fusion.filter.replay import replay
from tests.fusion.filter_reference import reference_replay, reference_step


class ReferenceStepFilter(BeliefFilter):
    """The baseline: BeliefFilter with the reference's per-row step (a dense
    transition matrix and filterpy.discrete_bayes.update) in place of its own."""

    def _advance(self, dt, cont, disc):
        return reference_step(self.belief, dt, self.rate_, self.active_, cont, disc)


def _best(fn, repeat: int = 5) -> tuple[float, float]:
    walls, cpus = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return min(walls), min(cpus)


COLD = ("import time; t = time.perf_counter(); from fusion.filter.replay import replay; "
        "from tests.fusion.test_filter_core import _random_batch; import numpy as np; "
        "b = _random_batch(np.random.default_rng(0)); replay(b); print(time.perf_counter() - t)")


def _cold_start() -> tuple[float, float, float]:
    """Seconds to the first replay in a fresh process: compiled with an empty numba
    cache (compiling), compiled with the cache it left (loading), and the baseline,
    the numpy loop (MRFETCH_NUMBA=0)."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": os.pathsep.join(sys.path)}
        runs = [env, env, {**env, "MRFETCH_NUMBA": "0"}]
        times = [float(subprocess.run([sys.executable, "-c", COLD], env=e, capture_output=True, text=True,
                                      check=True).stdout.split()[-1]) for e in runs]
    return times[0], times[1], times[2]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", nargs="?", help="dataset folder (default: the default event-sampled study)")
    ap.add_argument("--hz60", action="store_true", help="the default 60 Hz study")
    args = ap.parse_args(argv)
    path = args.dataset or default_dataset("60" if args.hz60 else "event")
    ds = read_dataset(path)
    print(f"load average {load()} at the start; numba {'installed' if replay_kernel.available() else 'not installed'}")
    with threadpool_limits(1):
        prep = prepare(ds)
        model = BFModel().fit(prep.parts)
        t0 = time.perf_counter()
        batch = model.batch(prep.parts)
        t_evidence = time.perf_counter() - t0
        n = len(batch.t)
        replay(batch, 0.85)  # numba: compiled (or loaded) before timing
        t_k, c_k = _best(lambda: replay(batch, 0.85))
        available = replay_kernel.available
        replay_kernel.available = lambda: False  # the numpy loop, for the baseline
        try:
            t_np, c_np = _best(lambda: replay(batch, 0.85))
        finally:
            replay_kernel.available = available
        t0, c0 = time.perf_counter(), time.process_time()
        reference_replay(batch, 0.85)
        t_ref, c_ref = time.perf_counter() - t0, time.process_time() - c0
        # live step latency on one participant's requests, the new step and the baseline alternately
        pid = prep.parts[0].participant_id
        objs = [ds.objects_of(pid).row(i) for i in range(prep.parts[0].n_objects)]
        calibration = Calibration().fit(ds.calibration_of(pid), pid)
        filters = {"BeliefFilter.step": BeliefFilter(objs, model, calibration),
                   "baseline (reference step)": ReferenceStepFilter(objs, model, calibration)}
        requests = [ds.request_rows(k) for k in ds.requests.of_participant(pid)[:5]]
        requests = [[rows.row(i) for i in range(len(rows))] for rows in requests]
        lat = {name: ([], []) for name in filters}
        for _ in range(3):
            for name, live in filters.items():
                for rows in requests:
                    live.reset()
                    for row in rows:
                        t0, c0 = time.perf_counter(), time.process_time()
                        live.step(row)
                        lat[name][0].append(time.perf_counter() - t0)
                        lat[name][1].append(time.process_time() - c0)
    which = "compiled (numba)" if replay_kernel.available() else "numpy loop (no numba)"
    print(f"dataset {path}: {n} datapoints, {len(batch)} requests, {batch.active.shape[1]} objects per scene")
    print(f"evidence (head, hands, speech) for all rows: {t_evidence:.2f} s ({n / t_evidence:,.0f} rows/s)")
    for label, (t, c) in ((f"batched replay, {which}", (t_k, c_k)), ("baseline: numpy loop", (t_np, c_np)),
                          ("filterpy per-row reference", (t_ref, c_ref))):
        print(f"{label:<36} wall {t * 1e3:8.1f} ms {n / t:12,.0f} datapoints/s;  cpu {c * 1e3:8.1f} ms "
              f"{n / c:12,.0f} datapoints/s")
    print(f"ratio replay / reference: wall {t_ref / t_k:.1f}x, cpu {c_ref / c_k:.1f}x; "
          f"replay / numpy loop: wall {t_np / t_k:.1f}x, cpu {c_np / c_k:.1f}x")
    for name, (w, c) in lat.items():
        print(f"{name:<26} median wall {np.median(w) * 1e6:6.0f} us (cpu {np.median(c) * 1e6:4.0f} us), "
              f"p95 wall {np.percentile(w, 95) * 1e6:6.0f} us over {len(w)} rows")
    if replay_kernel.available():
        cold, warm, plain = _cold_start()
        print(f"first replay in a fresh process (imports + a small batch): {cold:.2f} s with an empty numba cache, "
              f"{warm:.2f} s from the cache; baseline without numba (MRFETCH_NUMBA=0) {plain:.2f} s")
    print(f"load average {load()} at the end")


if __name__ == "__main__":
    main()
