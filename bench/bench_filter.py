"""Filter throughput: the batched replay against a per-row reference built on
filterpy.discrete_bayes.update, on the default simulated dataset (16 objects, all
modalities), plus the latency of the live BeliefFilter.step.

    PYTHONPATH=. python bench/bench_filter.py [DATASET]

Prints datapoints/s of both, their ratio, and the median step latency.  CPU time
(time.process_time, this process only) is reported beside wall time: on a shared
2-core machine the wall clock mostly measures the neighbours.
"""
from __future__ import annotations

import sys
import time

import numpy as np
from threadpoolctl import threadpool_limits

from fusion.filter.calibration import Calibration
from fusion.filter.belief_filter import BeliefFilter
from fusion.data.reader import read_dataset
from demo.default_data import default_dataset
from fusion.evaluation.folds import prepare
from fusion.filter.bf_model import BFModel
from fusion.filter.reference import reference_replay
from fusion.filter.replay import replay


def main(argv):
    path = argv[1] if len(argv) > 1 else default_dataset("event")
    ds = read_dataset(path)
    with threadpool_limits(1):
        prep = prepare(ds)
        model = BFModel().fit(prep.parts)
        t0 = time.perf_counter()
        batch = model.batch(prep.parts)
        t_evidence = time.perf_counter() - t0
        n = len(batch.t)
        times, cpus = [], []
        for _ in range(5):
            t0, c0 = time.perf_counter(), time.process_time()
            replay(batch, 0.85)
            times.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        t_batch, c_batch = min(times), min(cpus)
        t0, c0 = time.perf_counter(), time.process_time()
        reference_replay(batch, 0.85)
        t_ref, c_ref = time.perf_counter() - t0, time.process_time() - c0
        # live step latency on one participant's requests
        pid = prep.parts[0].participant_id
        objs = [ds.objects_of(pid).row(i) for i in range(prep.parts[0].n_objects)]
        live = BeliefFilter(objs, model, Calibration().fit(ds.calibration_of(pid), pid))
        lat, lat_cpu = [], []
        for k in ds.requests.of_participant(pid)[:5]:
            rows = ds.request_rows(k)
            live.reset()
            for i in range(len(rows)):
                row = rows.row(i)
                t0, c0 = time.perf_counter(), time.process_time()
                live.step(row)
                lat.append(time.perf_counter() - t0)
                lat_cpu.append(time.process_time() - c0)
    print(f"dataset {path}: {n} datapoints, {len(batch)} requests, {batch.active.shape[1]} objects per scene")
    print(f"evidence (head, hands, speech) for all rows: {t_evidence:.2f} s ({n / t_evidence:,.0f} rows/s)")
    print(f"batched replay:   wall {t_batch * 1e3:8.1f} ms  {n / t_batch:12,.0f} datapoints/s;"
          f"  cpu {c_batch * 1e3:8.1f} ms  {n / c_batch:12,.0f} datapoints/s")
    print(f"filterpy per-row: wall {t_ref * 1e3:8.1f} ms  {n / t_ref:12,.0f} datapoints/s;"
          f"  cpu {c_ref * 1e3:8.1f} ms  {n / c_ref:12,.0f} datapoints/s")
    print(f"ratio batched / reference: wall {t_ref / t_batch:.1f}x, cpu {c_ref / c_batch:.1f}x")
    print(f"BeliefFilter.step latency: median wall {np.median(lat) * 1e6:.0f} us (cpu {np.median(lat_cpu) * 1e6:.0f} us), "
          f"p95 wall {np.percentile(lat, 95) * 1e6:.0f} us over {len(lat)} rows")


if __name__ == "__main__":
    main(sys.argv)
