"""Run a benchmark step in a fresh process and report its wall time, CPU time and
peak memory: each figure of the benchmarks then has its own peak (a process's
peak resident size only grows) and no step inherits another's caches.

    from bench.measure import in_child
    wall, cpu, peak_mb, value = in_child("fusion.data.reader:inspect_dataset", folder)
"""
from __future__ import annotations

import importlib
import multiprocessing as mp
import os
import resource
import time


def _run(target: str, args, kwargs, conn) -> None:
    module, _, name = target.partition(":")
    fn = getattr(importlib.import_module(module), name)
    t0, c0 = time.perf_counter(), time.process_time()
    value = fn(*args, **kwargs)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    conn.send((wall, cpu, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, value))
    conn.close()
    # A spawned process's normal exit joins its non-daemon children first, and joblib's
    # idle loky workers count as such (they wait out their 300 s idle timeout): stop
    # them, so that a step that ran joblib ends when its work does.
    for worker in mp.active_children():
        worker.terminate()
        worker.join(10)


def in_child(target: str, *args, **kwargs):
    """``module:function`` called with the arguments in a spawned process: (wall s,
    CPU s of that process, peak resident MB of that process, the picklable value)."""
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_run, args=(target, args, kwargs, child))
    proc.start()
    child.close()
    out = parent.recv()
    proc.join()
    return out


def load() -> str:
    """The 1, 5 and 15 minute load averages, for the record."""
    return "/".join(f"{v:.1f}" for v in os.getloadavg())
