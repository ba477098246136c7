"""Simulator speed and calibration figures: ``mrfetch simulate`` with the
defaults (30 x 20, event-sampled) and at 60 Hz, simulation and writing timed
separately, plus the vectorised 60 Hz sensor sampling against a per-row loop
over the same timelines (the baseline, run in the same process).

    PYTHONPATH=. python bench/bench_simulate.py [--participants 30] [--requests 20] [--skip-60hz]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from fusion.data.writer import write_dataset
from demo.participants import sampling as smp
from demo.participants.behaviour import simulate_request
from demo.participants.simulation_config import SimulationConfig
from demo.participants.person import sample_person
from demo.participants.scene import make_scene
from demo.participants.sensors import request_signals
from demo.participants.simulate import TRUTH_FILE, simulate, truth_json


def timed_run(cfg: SimulationConfig, folder: Path) -> dict:
    t0 = time.perf_counter()
    ds, truth = simulate(cfg, seed=0)
    t1 = time.perf_counter()
    write_dataset(ds, folder)
    (folder / TRUTH_FILE).write_text(truth_json(truth))
    t2 = time.perf_counter()
    durations = [r["duration"] for p in truth["participants"].values() for r in p["requests"]]
    size = sum(p.stat().st_size for p in folder.iterdir())
    return {"simulate_s": t1 - t0, "write_s": t2 - t1, "rows": len(ds.datapoints), "requests": len(ds.requests),
            "calibration_rows": len(ds.calibration), "mean_duration": float(np.mean(durations)),
            "p5_duration": float(np.percentile(durations, 5)), "p95_duration": float(np.percentile(durations, 95)),
            "megabytes": size / 1e6}


def sampling_vs_loop(n_requests: int = 5, hz: float = 60.0) -> tuple[float, float, int]:
    """Seconds to sample ``n_requests`` timelines at ``hz``: vectorised, and one row at a time."""
    cfg = SimulationConfig(participants=1, requests=n_requests)
    ss = np.random.SeedSequence(0).spawn(1)[0]
    s_person, s_scene, *_, = ss.spawn(2)
    person = sample_person(np.random.default_rng(s_person), "p01", cfg.person, cfg.patterns)
    scene = make_scene(np.random.default_rng(s_scene), "p01")
    seeds = np.random.SeedSequence(1).spawn(n_requests)
    tls = [simulate_request(s, person, scene, scene[k]["object_id"], None, k, cfg) for k, s in enumerate(seeds)]
    times = [smp.fixed_times(tl.duration, hz) for tl in tls]
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for tl, t in zip(tls, times):
        request_signals(t, tl, person, cfg, rng)
    vec = time.perf_counter() - t0
    t0 = time.perf_counter()
    for tl, t in zip(tls, times):
        for x in t:
            request_signals(np.array([x]), tl, person, cfg, rng)
    loop = time.perf_counter() - t0
    return vec, loop, sum(len(t) for t in times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--participants", type=int, default=30)
    ap.add_argument("--requests", type=int, default=20)
    ap.add_argument("--skip-60hz", action="store_true")
    args = ap.parse_args()
    base = SimulationConfig(participants=args.participants, requests=args.requests)
    with tempfile.TemporaryDirectory() as tmp:
        runs = {"event": timed_run(base, Path(tmp) / "event")}
        if not args.skip_60hz:
            runs["60 Hz"] = timed_run(base.with_(sampling=60), Path(tmp) / "60hz")
    for name, r in runs.items():
        total = r["simulate_s"] + r["write_s"]
        print(f"{name:>6}: simulate {r['simulate_s']:.1f} s + write {r['write_s']:.1f} s = {total:.1f} s; "
              f"{r['rows']} rows ({r['rows'] / r['requests']:.1f} per request), {r['calibration_rows']} calibration "
              f"rows, {r['megabytes']:.0f} MB; request duration mean {r['mean_duration']:.1f} s "
              f"(5-95%: {r['p5_duration']:.1f}-{r['p95_duration']:.1f} s)")
    vec, loop, n = sampling_vs_loop()
    print(f"60 Hz sensor sampling of {n} rows: vectorised {vec * 1e3:.1f} ms, per-row loop {loop * 1e3:.0f} ms "
          f"(baseline): {loop / vec:.0f}x faster")
    print("paper: 42.9 s per request (429 min / 600), 51.2 datapoints per request (30705 / 600)")


if __name__ == "__main__":
    main()
