"""The spatial-language tables of docs/results.md and the plot of the gain against
the share of rounds with a spatial phrase (docs/images/spatial_share.png), from the
``mrfetch evaluate --models bf+tp,bf+tp+sl --json`` files in docs/results/:

    PYTHONPATH=. python docs/results/spatial_tables.py [--plot docs/images/spatial_share.png]

Files per share S of ``mrfetch simulate DIR --seed N --spatial-share S``:
``sl_default_seed{N}.json`` (S = 0, the default data), ``spatial25_seed{N}.json``,
``spatial_seed{N}.json`` (0.5), ``spatial75_seed{N}.json``, ``spatial1_seed{N}.json``
(1.0).  Every seed found is used.  Per seed: first-attempt accuracy mean +- SE
across participants, the paired one-tailed t-test of BF+TP+SL > BF+TP on the
per-participant accuracies (the JSON's), people better / worse; per share: the mean
over seeds and the same paired test pooled over every participant of every seed
(different simulated people per seed: independent pairs).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from fusion.evaluation.metrics import paired_test

HERE = Path(__file__).resolve().parent
SHARES = ((0.0, "sl_default_seed{}.json", "default"), (0.25, "spatial25_seed{}.json", "spatial 0.25"),
          (0.5, "spatial_seed{}.json", "spatial 0.5"), (0.75, "spatial75_seed{}.json", "spatial 0.75"),
          (1.0, "spatial1_seed{}.json", "spatial 1.0"))
A, B = "bf+tp", "bf+tp+sl"


def _per_participant(run: dict, model: str, key: str = "accuracy") -> np.ndarray:
    return np.array([p[key] for p in run["models"][model]["first"]["per_participant"]], float)


def _p(p: float) -> str:
    return f"{p:.2g}" if p < 0.001 else f"{p:.2g}" if p < 0.01 else f"{p:.2f}".rstrip("0").rstrip(".")


def load(folder: Path = HERE) -> dict[float, dict[int, dict]]:
    """{share: {seed: evaluate JSON}} of the files found."""
    out: dict[float, dict[int, dict]] = {}
    for share, pattern, _ in SHARES:
        for seed in range(10):
            f = folder / pattern.format(seed)
            if f.exists():
                out.setdefault(share, {})[seed] = json.loads(f.read_text())
    return out


def share_rows(share: float, label: str, runs: dict[int, dict]) -> tuple[list[str], dict]:
    """Markdown rows (each seed, the mean, the pooled test) and the share's figures."""
    rows, gains, a_all, b_all = [], [], [], []
    for seed, run in sorted(runs.items()):
        fa, fb = run["models"][A]["first"], run["models"][B]["first"]
        a, b = _per_participant(run, A), _per_participant(run, B)
        _, _, p, _, md, _ = paired_test(a, b, "greater")
        gains.append(fb["accuracy_mean"] - fa["accuracy_mean"])
        a_all.append(a)
        b_all.append(b)
        rows.append(f"| {label} | {seed} | {fa['accuracy_mean']:.2f} +- {fa['accuracy_se']:.2f}% | "
                    f"{fb['accuracy_mean']:.2f} +- {fb['accuracy_se']:.2f}% | {gains[-1]:+.2f} | {_p(p)} | "
                    f"{int((b > a).sum())} / {int((b < a).sum())} | {fa['time_mean']:.2f} -> {fb['time_mean']:.2f} |")
    a, b = np.concatenate(a_all), np.concatenate(b_all)
    t, df, p, n, md, _ = paired_test(a, b, "greater")
    _, _, p2, _, _, _ = paired_test(a, b, "two-sided")
    d = b - a
    se = float(d.std(ddof=1) / np.sqrt(len(d)))
    per_seed_p = [paired_test(_per_participant(r, A), _per_participant(r, B), "greater")[2] for r in runs.values()]
    rows.append(f"| **{label}** | **mean** | **{a.mean():.2f}%** | **{b.mean():.2f}%** | **{md:+.2f}** | "
                f"p < 0.01 on {sum(q < 0.01 for q in per_seed_p)} of {len(per_seed_p)} | | |")
    rows.append(f"| **{label}** | **pooled, {n} people** | | | **{md:+.2f} +- {se:.2f}** | "
                f"**{p:.2g}** (t = {t:.2f}, df {df}; two-sided {p2:.2g}) | {int((d > 0).sum())} / {int((d < 0).sum())} | |")
    return rows, {"share": share, "seeds": sorted(runs), "gain_per_seed": gains, "gain": md, "gain_se": se,
                  "p_pooled": p, "bf+tp": float(a.mean()), "bf+tp+sl": float(b.mean()), "n": n}


HEADER = ["| data | seed | BF+TP | BF+TP+SL | difference | p (one-tailed) | better / worse | time BF+TP -> BF+TP+SL (s) |",
          "|:--|--:|--:|--:|--:|--:|--:|--:|"]


def plot(figures: list[dict], path: Path) -> None:
    import matplotlib  # optional at import time: only the plot needs it
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.array([f["share"] for f in figures])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.4), constrained_layout=True)
    ax1.plot(x, [f["bf+tp"] for f in figures], "o-", label="BF+TP")
    ax1.plot(x, [f["bf+tp+sl"] for f in figures], "d-.", label="BF+TP+SL")
    ax1.set_xlabel("share of rounds with a true spatial phrase")
    ax1.set_ylabel("first-attempt accuracy (%)")
    ax1.legend()
    ax1.set_title("accuracy, all participants of all seeds")
    for f in figures:
        ax2.plot([f["share"]] * len(f["gain_per_seed"]), f["gain_per_seed"], ".", color="0.6")
    ax2.errorbar(x, [f["gain"] for f in figures], yerr=[1.96 * f["gain_se"] for f in figures], fmt="d-", capsize=3,
                 color="C1", label="mean, 95% CI (pooled)")
    ax2.plot([], [], ".", color="0.6", label="each seed")
    ax2.axhline(5.0, ls="--", color="k", lw=0.8, label="issue's goal, 5 points")
    ax2.axhline(0.0, color="k", lw=0.5)
    ax2.set_xlabel("share of rounds with a true spatial phrase")
    ax2.set_ylabel("BF+TP+SL - BF+TP (points)")
    ax2.set_title("first-attempt gain")
    ax2.legend(fontsize=8, loc="upper left")
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plot", type=Path)
    args = ap.parse_args(argv)
    found = load()
    labels = {s: label for s, _, label in SHARES}
    figures = []
    print("\n".join(HEADER))
    for share in sorted(found):
        rows, fig = share_rows(share, labels[share], found[share])
        print("\n".join(rows))
        figures.append(fig)
    print()
    print(json.dumps(figures, indent=1))
    if args.plot:
        plot(figures, args.plot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
