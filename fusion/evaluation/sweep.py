"""Threshold sweep: accuracy against decision time per model, the trade-off a
user picks the decision threshold from.

The models are fitted once per fold, and one replay per model serves every
threshold (fusion.evaluation.folds.run_fold takes a list of thresholds and runs
them side by side: fusion.filter.replay.replay_thresholds).
"""
from __future__ import annotations

import numpy as np

from fusion.config import check_threshold
from fusion.data import atomic
from fusion.evaluation.metrics import PROTOCOLS, evaluate_results
from fusion.evaluation.report import MODEL_NAMES
from fusion.evaluation.runner import FoldResults, by_threshold

SWEEP_START, SWEEP_STOP, SWEEP_STEP = 0.5, 0.99, 0.01
# Line style per model, so that models with identical curves stay visible.
STYLES: dict[str, dict] = {
    "bf": {"linestyle": "-", "marker": "o", "markersize": 3},
    "bf+tp": {"linestyle": "--", "marker": "s", "markersize": 4, "mfc": "none"},
    "bf+tp+oa": {"linestyle": ":", "marker": "^", "markersize": 3},
    "bf+tp+sl": {"linestyle": "-.", "marker": "d", "markersize": 3},
}


def sweep_thresholds(start: float = SWEEP_START, stop: float = SWEEP_STOP, step: float = SWEEP_STEP) -> list[float]:
    """start, start+step, ..., stop (stop always included), rounded to 6 decimals."""
    start, stop = check_threshold(start, "the sweep's start"), check_threshold(stop, "the sweep's stop")
    if start > stop or not step > 0:
        raise ValueError(f"need start <= stop and step > 0, got {start}, {stop}, {step}")
    n = int(np.floor((stop - start) / step + 1e-9))
    out = [round(start + k * step, 6) for k in range(n + 1)]
    if out[-1] < stop - 1e-9:
        out.append(round(stop, 6))
    return out


def sweep_table(results: FoldResults, thresholds, dataset: str = "") -> dict:
    """{"thresholds": [...], "models": {model: {protocol: {"accuracy_mean": [...],
    "accuracy_se": [...], "time_mean": [...], "time_se": [...], "attempts_mean": [...]}}}}"""
    thresholds = [float(t) for t in thresholds]
    models = tuple(next(iter(results.values())))
    keys = ("accuracy_mean", "accuracy_se", "time_mean", "time_se", "attempts_mean", "forced_share")
    out = {m: {p: {k: [] for k in keys} for p in PROTOCOLS} for m in models}
    for th in thresholds:
        ev = evaluate_results(by_threshold(results, th), dataset, th, models)
        for m in models:
            for p in PROTOCOLS:
                s = ev.summaries[m][p]
                for k in keys:
                    out[m][p][k].append(getattr(s, k))
    return {"thresholds": thresholds, "models": out}


def plot_sweep(table: dict, path, mark: float | None = None, title: str = "") -> None:
    """Accuracy against decision time, one line per model, one panel per
    protocol; thresholds annotated every 0.1 and ``mark`` (the evaluated
    threshold) circled.  Written as PNG with the Agg backend."""
    # matplotlib deferred on purpose: heavy to import, and only plots need it.
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    ths = np.asarray(table["thresholds"])
    fig = Figure(figsize=(11, 4.6), dpi=120)
    axes = fig.subplots(1, len(PROTOCOLS), sharey=True)
    for ax, proto in zip(axes, PROTOCOLS):
        for m, per in table["models"].items():
            t = np.asarray(per[proto]["time_mean"], dtype=float)
            a = np.asarray(per[proto]["accuracy_mean"], dtype=float)
            (line,) = ax.plot(t, a, label=MODEL_NAMES.get(m, m), **STYLES.get(m, {"marker": "."}))
            for k, th in enumerate(ths):
                if abs(th * 10 - round(th * 10)) < 1e-6 or k == len(ths) - 1:
                    ax.annotate(f"{th:g}", (t[k], a[k]), textcoords="offset points", xytext=(4, 4),
                                fontsize=7, color=line.get_color())
            if mark is not None:
                k = int(np.argmin(np.abs(ths - mark)))
                if abs(ths[k] - mark) < 1e-9:
                    ax.plot(t[k], a[k], "o", mfc="none", ms=10, color=line.get_color())
        ax.set_title("first attempt" if proto == "first" else "multiple attempts")
        ax.set_xlabel("decision time (s from speech onset)")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("accuracy (%)")
    axes[0].legend(loc="best")
    fig.suptitle(title or f"threshold sweep {ths[0]:g}..{ths[-1]:g}" + (f" (circled: {mark:g})" if mark else ""))
    fig.tight_layout()
    with atomic.replacing(path) as tmp:  # a reader finds the whole PNG or the old one
        fig.savefig(tmp, format="png")
