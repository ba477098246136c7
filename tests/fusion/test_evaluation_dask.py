"""The fold runner on a dask.distributed cluster (joblib's dask backend) gives the
serial results.  Skipped where dask.distributed is not installed."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from sklearn.exceptions import ConvergenceWarning  # noqa: E402

from fusion.evaluation.folds import prepare  # noqa: E402
from fusion.evaluation.runner import run_folds  # noqa: E402
from fusion.temporal.tp_model import TemporalPriorWarning  # noqa: E402

MODELS = ("bf", "bf+tp")


@pytest.fixture(scope="module")
def prepared():
    from demo.participants.simulate import simulate
    from demo.participants.simulation_config import SceneConfig, SimulationConfig

    dataset, _ = simulate(SimulationConfig(participants=3, requests=2, scene=SceneConfig(n_objects=8)), seed=1)
    return prepare(dataset)


class WhereWarning(UserWarning):
    pass


def _say_where(prepared, held):
    """busy_time hook that reports which dask worker ran the fold (as a warning,
    which the runner carries back)."""
    try:
        where = distributed.get_worker().address
    except ValueError:
        where = "not on a dask worker"
    warnings.warn(f"fold {held} ran on {where}", WhereWarning)
    return None


def test_dask_cluster_equals_serial(prepared):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", WhereWarning)
        # the tiny training sets' expected prior warnings
        warnings.simplefilter("ignore", TemporalPriorWarning)
        warnings.simplefilter("ignore", ConvergenceWarning)
        serial = run_folds(prepared, MODELS, thresholds=[0.85], progress=False)
        # two in-process workers: joblib runs a one-thread cluster's folds locally
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                      dashboard_address=None) as cluster:
            workers = set(cluster.scheduler_info["workers"])
            on_dask = run_folds(prepared, MODELS, thresholds=[0.85], backend="dask",
                                scheduler=cluster.scheduler_address, progress=False, busy_time_for=_say_where)
    where = sorted(str(w.message).split(" [")[0] for w in caught if w.category is WhereWarning)
    assert [w.split(" ran on ")[0] for w in where] == [f"fold {h}" for h in range(3)]
    assert {w.split(" ran on ")[1] for w in where} <= workers
    assert list(on_dask) == list(serial)
    for pid in serial:
        for m in MODELS:
            a, b = serial[pid][m][0.85], on_dask[pid][m][0.85]
            for k in a.attempts:
                assert np.array_equal(a.attempts[k], b.attempts[k]), (pid, m, k)
            assert np.array_equal(a.multi_time, b.multi_time, equal_nan=True)


def test_single_thread_cluster_says_folds_run_locally(prepared):
    serial = run_folds(prepared, ("bf",), progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        with pytest.warns(UserWarning, match="single worker thread"):
            local = run_folds(prepared, ("bf",), backend="dask", scheduler=cluster.scheduler_address,
                              progress=False)
    for pid in serial:
        assert np.array_equal(serial[pid]["bf"][0.85].attempts["t"], local[pid]["bf"][0.85].attempts["t"])
