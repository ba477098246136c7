"""The live view's cost on the filter's hot path: ``BeliefFilter.step`` per row alone
(the baseline) against ``step`` followed by ``LiveView.row`` (the view started, its
thread drawing on a viser server), alternately in the same process, over one
participant's requests of the default simulated dataset.

    PYTHONPATH=. python bench/bench_view_live.py [DATASET]

Prints the median and p95 wall time per row of each, their ratio, and how many rows
the view drew.  Needs the 'view' extra (viser).  No browser is connected: a connected
page costs the view's thread (and the websocket's), not the caller.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

from bench.measure import load
from demo.default_data import default_dataset
from demo.view.live import LiveView
from fusion.data.reader import read_dataset
from fusion.evaluation.folds import prepare
from fusion.filter.belief_filter import BeliefFilter
from fusion.filter.bf_model import BFModel
from fusion.filter.calibration import Calibration


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", nargs="?", help="dataset folder (default: the default event-sampled study)")
    ap.add_argument("--requests", type=int, default=5, help="requests of the first participant (default 5)")
    args = ap.parse_args(argv)
    path = args.dataset or default_dataset("event")
    ds = read_dataset(path)
    print(f"load average {load()} at the start")
    with threadpool_limits(1):
        prep = prepare(ds)
        model = BFModel().fit(prep.parts)
        pid = prep.parts[0].participant_id
        objs = ds.objects_of(pid).rows()
        calibration = Calibration().fit(ds.calibration_of(pid), pid)
        filt = BeliefFilter(objs, model, calibration)
        requests = [ds.request_rows(k).rows() for k in ds.requests.of_participant(pid)[: args.requests]]
        view = LiveView(objs, participant_id=pid, port=0, title="bench").start()
        lat = {"step alone (baseline)": [], "step + LiveView.row": []}
        try:
            for _ in range(3):
                for name, fed in (("step alone (baseline)", False), ("step + LiveView.row", True)):
                    for rid, rows in enumerate(requests):
                        filt.reset()
                        if fed:
                            view.new_request(rid)
                        for row in rows:
                            t0 = time.perf_counter()
                            b = filt.step(row)
                            if fed:
                                view.row(row, b)
                            lat[name].append(time.perf_counter() - t0)
            view.wait_idle(60)
        finally:
            view.close()
    for name, w in lat.items():
        print(f"{name:<24} median {np.median(w) * 1e6:6.1f} us, p95 {np.percentile(w, 95) * 1e6:6.1f} us "
              f"over {len(w)} rows")
    base, fed = (np.median(v) for v in lat.values())
    print(f"ratio (step + LiveView.row) / step alone: median {fed / base:.2f}x; the view applied "
          f"{view.applied} updates, rejected {view.rejected}")
    print(f"load average {load()} at the end")


if __name__ == "__main__":
    main()
