"""One-screen summary of a dataset, as ``mrfetch validate`` prints it."""
from __future__ import annotations

import numpy as np

from fusion.data.dataset import Dataset


def summarise(dataset: Dataset) -> dict:
    """Counts and request statistics.  A request's duration is the ``t`` of its
    last row (it ends there, when the participant confirmed the object)."""
    req = dataset.requests
    t = dataset.datapoints["t"]
    ends = req.offsets[1:] - 1
    durations = t[ends] if len(req) else np.zeros(0)
    _, per_scene = np.unique(dataset.objects["participant_id"].astype(str), return_counts=True)
    return {
        "participants": len(dataset.participants),
        "requests": len(req),
        "datapoints": len(dataset.datapoints),
        "calibration_rows": 0 if dataset.calibration is None else len(dataset.calibration),
        "sampling": dataset.meta.get("sampling", "unspecified"),
        "duration_mean_s": float(durations.mean()) if len(durations) else float("nan"),
        "duration_median_s": float(np.median(durations)) if len(durations) else float("nan"),
        "datapoints_per_request_mean": float(req.lengths.mean()) if len(req) else float("nan"),
        "objects_per_scene_mean": float(per_scene.mean()) if len(per_scene) else float("nan"),
        "objects_per_scene_min": int(per_scene.min()) if len(per_scene) else 0,
        "objects_per_scene_max": int(per_scene.max()) if len(per_scene) else 0,
    }


def format_summary(s: dict) -> str:
    return "\n".join([
        f"participants: {s['participants']}",
        f"requests: {s['requests']}",
        f"datapoints: {s['datapoints']} (sampling: {s['sampling']})",
        f"calibration rows: {s['calibration_rows']}",
        f"request duration: mean {s['duration_mean_s']:.2f} s, median {s['duration_median_s']:.2f} s",
        f"datapoints per request: mean {s['datapoints_per_request_mean']:.1f}",
        f"objects per scene: mean {s['objects_per_scene_mean']:.1f}, min {s['objects_per_scene_min']}, "
        f"max {s['objects_per_scene_max']}",
    ])
