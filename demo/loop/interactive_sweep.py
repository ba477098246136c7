"""The live loop's threshold sweep and the cost-aware commit's comparison with
the best fixed threshold (docs/interactive.md).

In the live loop a low threshold costs wrong picks and the person's patience
(they give up after enough wrong previews) and a high one costs waiting, so the
best threshold is a trade-off: :func:`best_threshold` takes, per model, the
threshold with the shortest mean time to handover among those whose success
rate is within ``SUCCESS_SLACK`` of the sweep's best.
"""
from __future__ import annotations

import math

import numpy as np

from demo.loop.interactive_report import model_summary, paired, per_model
from fusion.data import atomic
from fusion.evaluation.report import MODEL_NAMES
from fusion.evaluation.sweep import STYLES

SUCCESS_SLACK = 0.01  # a threshold is as successful as the best if within one percentage point
KEYS = ("success_rate", "success_rate_se", "time_to_handover_mean", "time_to_handover_se", "attempts_mean",
        "wrong_attempts_mean", "gave_up_share", "decision_time_first_mean", "forced_share")


def sweep_table(sweep_runs: dict, models) -> dict:
    """``sweep_runs``: threshold -> PersonRun list.  {"thresholds": [...], "models":
    {model: {key: [value per threshold]}}, "best": {model: {"threshold", ...}}}."""
    ths = sorted(sweep_runs)
    out = {m: {k: [] for k in KEYS} for m in models}
    for th in ths:
        people = per_model(sweep_runs[th], models)
        for m in models:
            s = model_summary(people[m])
            for k in KEYS:
                out[m][k].append(s[k])
    table = {"thresholds": ths, "models": out}
    table["best"] = {m: best_threshold(table, m) for m in models}
    return table


def best_threshold(table: dict, model: str) -> dict:
    """The best fixed threshold of ``model`` in a sweep table (see the module docstring)."""
    ths = table["thresholds"]
    s = np.asarray(table["models"][model]["success_rate"], dtype=float)
    tth = np.asarray(table["models"][model]["time_to_handover_mean"], dtype=float)
    ok = np.isfinite(s) & np.isfinite(tth)
    if not ok.any():
        return {"threshold": None, "success_rate": math.nan, "time_to_handover_mean": math.nan}
    good = ok & (s >= np.nanmax(s[ok]) - SUCCESS_SLACK)
    k = int(np.flatnonzero(good)[np.argmin(tth[good])])
    return {"threshold": ths[k], "success_rate": float(s[k]), "time_to_handover_mean": float(tth[k])}


def compare_policies(cost_runs, sweep_runs: dict, table: dict, models) -> dict:
    """Per model, the cost-aware commit against the best fixed threshold of the sweep, on
    the same people: both policies' success rate and mean time to handover, and paired
    one-tailed t-tests (cost < threshold on time to handover, cost > threshold on success)."""
    cost_people = per_model(cost_runs, models)
    out = {}
    for m in models:
        best = table["best"][m]
        if best["threshold"] is None:
            out[m] = {"best_threshold": None}
            continue
        th_people = per_model(sweep_runs[best["threshold"]], [m])[m]
        c, f = model_summary(cost_people[m]), model_summary(th_people)
        label = MODEL_NAMES.get(m, m)
        out[m] = {
            "best_threshold": best["threshold"],
            "cost": {k: c[k] for k in ("success_rate", "time_to_handover_mean", "time_to_handover_se",
                                       "attempts_mean", "decision_time_first_mean")},
            "threshold": {k: f[k] for k in ("success_rate", "time_to_handover_mean", "time_to_handover_se",
                                            "attempts_mean", "decision_time_first_mean")},
            "tests": [dict(paired(th_people, cost_people[m], metric, f"{label} threshold {best['threshold']:g}",
                                  f"{label} cost"), model=m) for metric in ("time_to_handover", "success")],
        }
    return out


def plot_sweep(table: dict, path, mark: float | None = None, cost: dict | None = None, title: str = "") -> None:
    """Success rate and time to handover against the threshold, one line per model
    (error bars: SE across people); ``mark`` circles the run's threshold, ``cost``
    (the cost-aware commit's model summaries) draws its figures as dashed lines."""
    # matplotlib deferred on purpose: heavy to import, and only plots need it.
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    ths = np.asarray(table["thresholds"], dtype=float)
    fig = Figure(figsize=(11, 4.4), dpi=120)
    axes = fig.subplots(1, 2, sharex=True)
    panels = (("success_rate", "success_rate_se", 100.0, "success rate (%)"),
              ("time_to_handover_mean", "time_to_handover_se", 1.0, "time to handover (s, handed over)"))
    for ax, (key, se_key, scale, label) in zip(axes, panels):
        for m, per in table["models"].items():
            y = scale * np.asarray(per[key], dtype=float)
            se = scale * np.nan_to_num(np.asarray(per[se_key], dtype=float))
            line = ax.errorbar(ths, y, yerr=se, capsize=2, label=MODEL_NAMES.get(m, m),
                               **STYLES.get(m, {"marker": "."}))[0]
            best = table.get("best", {}).get(m, {}).get("threshold")
            if best is not None:
                k = int(np.argmin(np.abs(ths - best)))
                ax.plot(ths[k], y[k], "*", ms=11, color=line.get_color())
            if mark is not None and np.any(np.abs(ths - mark) < 1e-9):
                k = int(np.argmin(np.abs(ths - mark)))
                ax.plot(ths[k], y[k], "o", mfc="none", ms=10, color=line.get_color())
            if cost is not None and m in cost and cost[m].get(key) is not None:
                ax.axhline(scale * cost[m][key], ls="--", lw=1, color=line.get_color())
        ax.set_xlabel("decision threshold")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    note = "star: best fixed threshold" + ("; dashed: cost-aware commit" if cost else "")
    fig.suptitle((title or "interactive threshold sweep") + f" ({note})", fontsize=10)
    fig.tight_layout()
    with atomic.replacing(path) as tmp:  # a reader never sees half an image
        fig.savefig(tmp, format="png")
