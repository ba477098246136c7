"""Simulator speed and calibration figures: ``mrfetch simulate`` with the
defaults (30 x 20, event-sampled) and at 60 Hz, simulation and writing timed
separately, plus the vectorised 60 Hz sensor sampling against a per-row loop
over the same timelines (the baseline, run in the same process), and the
rows a live reactive person hands out through ``next_row``.

    PYTHONPATH=. python bench/bench_simulate.py [--participants 30] [--requests 20] [--skip-60hz]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from demo.participants import sampling as smp
from demo.participants.reactive import ReactivePerson
from demo.participants.seeds import WIZARD_STREAM, child_seed
from demo.participants.sensors import request_signals
from demo.participants.simulate import TRUTH_FILE, simulate, truth_json
from demo.participants.simulation_config import SimulationConfig
from demo.participants.wizard import SimulatedWizard, record_request
from fusion.data.writer import write_dataset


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


def _recorded(person: ReactivePerson, n_requests: int) -> list:
    """The finished timelines of a person's first requests, talked through with the wizard."""
    out = []
    for k, target in enumerate(person.targets(n_requests)):
        rng = np.random.default_rng(child_seed(person.request_seed(k), WIZARD_STREAM))
        record_request(person, SimulatedWizard(rng, person.scene, target, person.config.wizard), k, target)
        out.append(person.timeline())
    return out


def sampling_vs_loop(n_requests: int = 5, hz: float = 60.0) -> tuple[float, float, int]:
    """Seconds to sample ``n_requests`` timelines at ``hz``: vectorised, and one row at a time."""
    person = ReactivePerson(0, 0, SimulationConfig(participants=1, requests=n_requests))
    tls = _recorded(person, n_requests)
    times = [smp.fixed_times(tl.duration, hz) for tl in tls]
    cfg = person.config
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for tl, t in zip(tls, times):
        request_signals(t, tl, person.person, cfg, rng)
    vec = time.perf_counter() - t0
    t0 = time.perf_counter()
    for tl, t in zip(tls, times):
        for x in t:
            request_signals(np.array([x]), tl, person.person, cfg, rng)
    loop = time.perf_counter() - t0
    return vec, loop, sum(len(t) for t in times)


def live_rows(n_requests: int = 20, sampling="event") -> tuple[float, int]:
    """Seconds and rows for a live person's requests pulled through next_row,
    the robot showing the right block once the person's first utterance is heard."""
    person = ReactivePerson(0, 0, SimulationConfig(sampling=sampling))
    n = 0
    t0 = time.perf_counter()
    for k, target in enumerate(person.targets(n_requests)):
        person.start(k, target)
        shown = False
        while (row := person.next_row()) is not None:
            n += 1
            if not shown and row["t"] >= person.utterances[0]["last_heard"]:
                person.show(target, row["t"], row["t"] + 5.0)
                shown = True
    return time.perf_counter() - t0, n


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
    for sampling in ("event", 60):
        secs, rows = live_rows(sampling=sampling)
        print(f"live person, 20 requests through next_row ({sampling}): {rows} rows in {secs:.2f} s "
              f"({rows / secs:,.0f} rows/s)")
    print("paper: 42.9 s per request (429 min / 600), 51.2 datapoints per request (30705 / 600)")


if __name__ == "__main__":
    main()
