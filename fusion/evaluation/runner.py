"""Run the leave-one-participant-out folds serially, in parallel with joblib, or
on a dask.distributed cluster through joblib's dask backend.

Every fold is a pure function of (prepared, held-out index, models, config,
thresholds, seed), run with single-threaded BLAS in every mode, so the results do
not depend on the backend, the number of jobs or the order folds finish in.
Local workers get the prepared data through one pickle file written once per run
(each worker process loads it once), not a pickle per fold; a dask cluster gets
them scattered once.  Warnings raised inside a fold (in a worker process they would be lost) are
recorded there and re-raised here once, naming the folds they came from.
"""
from __future__ import annotations

import os
import pickle
import sys
import tempfile
import threading
import warnings
from typing import Callable

from joblib import Parallel, delayed, parallel_config
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from fusion.config import PAPER_MODELS, FilterConfig, check_models
from fusion.evaluation.folds import Prepared, run_fold

BACKENDS: tuple[str, ...] = ("loky", "dask")
LOCAL_SCHEDULER = "local"

# {participant id: {model: {threshold: ReplayResult}}}
FoldResults = dict


# Warning capture and the BLAS limit are process-wide state: folds run by several
# threads of one process (a multi-threaded dask worker) take turns.
_PROCESS_STATE = threading.Lock()


def _fold_task(prepared: Prepared, held: int, models, config: FilterConfig, thresholds, seed: int,
               busy_time_for: Callable | None):
    """One fold, in whatever process runs it: (held, results, recorded warnings)."""
    if threading.current_thread() is threading.main_thread():
        return _fold(prepared, held, models, config, thresholds, seed, busy_time_for)
    with _PROCESS_STATE:
        return _fold(prepared, held, models, config, thresholds, seed, busy_time_for)


def _fold(prepared, held, models, config, thresholds, seed, busy_time_for):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # The GMMs' EM works on 3x3 matrices: BLAS threads only add overhead there
        # (and contention when folds run in parallel).
        with threadpool_limits(limits=1, user_api="blas"):
            busy_time = busy_time_for(prepared, held) if busy_time_for is not None else None
            out = run_fold(prepared, held, models, config, thresholds=thresholds, busy_time=busy_time, seed=seed)
    return held, out, [(w.category, str(w.message)) for w in caught]


# In a loky worker: the prepared data of the current run, loaded once per worker
# process from the file the parent pickled them to once (instead of once per fold).
_WORKER_PREPARED: dict[str, Prepared] = {}


def _fold_task_from_file(path: str, held: int, *args):
    prepared = _WORKER_PREPARED.get(path)
    if prepared is None:
        _WORKER_PREPARED.clear()
        with open(path, "rb") as f:
            prepared = pickle.load(f)
        _WORKER_PREPARED[path] = prepared
    return _fold_task(prepared, held, *args)


def _reraise(records: dict[int, list], participants: list[str]) -> None:
    """Each distinct (category, message) once, with the folds that raised it."""
    seen: dict[tuple, list[str]] = {}
    for held in sorted(records):
        for cat, msg in records[held]:
            seen.setdefault((cat, msg), []).append(participants[held])
    for (cat, msg), folds in seen.items():
        where = ", ".join(folds) if len(folds) <= 5 else f"{', '.join(folds[:5])} and {len(folds) - 5} more"
        warnings.warn(f"{msg} [fold(s) holding out {where}]", cat, stacklevel=3)


def _progress_bar(total: int, progress: bool | None):
    disable = (not sys.stderr.isatty()) if progress is None else not progress
    return tqdm(total=total, desc="folds", unit="fold", file=sys.stderr, disable=disable, leave=False)


def run_folds(prepared: Prepared, models=PAPER_MODELS, config: FilterConfig = FilterConfig(), thresholds=None, *,
              jobs: int = 1, backend: str = "loky", scheduler: str | None = None, seed: int = 0,
              progress: bool | None = None, busy_time_for: Callable | None = None,
              folds=None) -> FoldResults:
    """All folds (or the held-out indices ``folds``): {participant: {model: {threshold: ReplayResult}}},
    in the order of ``prepared.participants``.

    jobs: 1 runs in this process; N > 1 (or -1: all cores) runs N joblib workers.
    backend: "loky" (local processes) or "dask" (joblib's dask backend on the
    dask.distributed cluster at ``scheduler``, an address such as
    "tcp://host:8786", or "local" to start a LocalCluster of ``jobs`` workers).
    progress: a tqdm bar over finished folds on stderr; None = only when stderr is
    a terminal.  busy_time_for(prepared, held) -> busy_time callable for the
    replay (the robot's cost of a wrong guess; None: no cost) -- it must be
    picklable when folds run in other processes.
    """
    models = check_models(models)
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
    if not isinstance(jobs, int) or jobs == 0 or jobs < -1:
        raise ValueError(f"jobs must be a positive integer or -1 (all cores), got {jobs!r}")
    if backend == "dask" and not scheduler:
        raise ValueError(f"the dask backend needs a scheduler address (or {LOCAL_SCHEDULER!r})")
    n = len(prepared.parts)
    if n < 2:
        raise ValueError(f"leave-one-participant-out needs at least two participants, got {n}")
    held_out = list(range(n)) if folds is None else [int(h) for h in folds]
    thresholds = [config.threshold] if thresholds is None else [float(t) for t in thresholds]
    args = (models, config, thresholds, int(seed), busy_time_for)

    results: dict[int, dict] = {}
    records: dict[int, list] = {}
    bar = _progress_bar(len(held_out), progress)
    try:
        if backend == "loky" and jobs == 1:
            stream = (_fold_task(prepared, h, *args) for h in held_out)
            _collect(stream, results, records, bar)
        elif backend == "loky":

            with tempfile.TemporaryDirectory(prefix="mrfetch-folds-") as tmp:
                path = os.path.join(tmp, "prepared.pkl")
                with open(path, "wb") as f:
                    pickle.dump(prepared, f, protocol=pickle.HIGHEST_PROTOCOL)
                par = Parallel(n_jobs=jobs, backend="loky", return_as="generator_unordered")
                _collect(par(delayed(_fold_task_from_file)(path, h, *args) for h in held_out), results, records, bar)
        else:
            _run_dask(prepared, held_out, args, jobs, scheduler, results, records, bar)
    finally:
        bar.close()
    _reraise(records, prepared.participants)
    pids = prepared.participants
    return {pids[h]: results[h] for h in sorted(results)}


def _collect(stream, results, records, bar) -> None:
    for held, out, caught in stream:
        results[held] = out
        records[held] = caught
        bar.update(1)


def _run_dask(prepared, held_out, args, jobs, scheduler, results, records, bar) -> None:
    # dask.distributed deferred on purpose: an optional dependency (mrfetch[dask]),
    # needed only by this backend.
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - exercised only without dask
        raise ImportError("the dask backend needs dask.distributed: pip install 'mrfetch[dask]'") from exc

    cluster = None
    if scheduler == LOCAL_SCHEDULER:
        cluster = LocalCluster(n_workers=os.cpu_count() if jobs == -1 else jobs, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        if sum(client.ncores().values()) == 1:
            warnings.warn(f"the dask cluster at {client.scheduler.address} has a single worker thread, so joblib "
                          "runs the folds in this process instead (same results)", UserWarning, stacklevel=3)
        # scatter: the prepared data go to the workers once, not once per fold.
        with parallel_config(backend="dask", scatter=[prepared], wait_for_workers_timeout=60):
            par = Parallel(n_jobs=-1, return_as="generator_unordered")
            _collect(par(delayed(_fold_task)(prepared, h, *args) for h in held_out), results, records, bar)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def by_threshold(results: FoldResults, threshold: float) -> dict[str, dict]:
    """{participant: {model: ReplayResult}} at one of the thresholds that were run."""
    out = {}
    for pid, per_model in results.items():
        row = {}
        for m, per_th in per_model.items():
            match = [th for th in per_th if abs(th - threshold) < 1e-12]
            if not match:
                raise KeyError(f"threshold {threshold!r} was not run (ran {sorted(per_th)})")
            row[m] = per_th[match[0]]
        out[pid] = row
    return out
