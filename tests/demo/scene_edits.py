"""Scenes edited for fault paths: blocks moved where the robot cannot reach them."""
from __future__ import annotations

import numpy as np

from fusion.data.dataset import Dataset, Table

OUT_OF_REACH_X = -0.47  # the participant's edge of the table: 0.95 m from the robot's base


def moved_out_of_reach(ds: Dataset, pid: str, object_ids) -> Dataset:
    """The dataset with the scene edited: ``object_ids`` of ``pid`` stand at the
    participant's edge of the table (same y), beyond the arm's reach."""
    cols = {k: v.copy() for k, v in ds.objects.columns.items()}
    for oid in object_ids:
        (i,) = np.flatnonzero((cols["participant_id"] == pid) & (cols["object_id"] == oid))
        cols["x"][i] = OUT_OF_REACH_X
    return Dataset(dict(ds.meta), Table(cols), ds.datapoints, ds.calibration, ds.source)
