"""The threshold sweeps of ``mrfetch interact --policy cost --sweep`` as one Markdown
page: per run and model the sweep (success, time to handover, give-ups, wrong previews),
the best fixed threshold and whether it lies inside the sweep, and the cost-aware
commit against it (the paired one-tailed tests the command wrote).

    python docs/results/interact_sweeps.py [JSON ...] [--out docs/results/interact_sweeps.md]

Default JSON: docs/results/interact_cost_sweep.json (seed 0) and
docs/results/interact_seed1_cost_sweep.json (seed 1), each written by

    mrfetch interact [--seed 1] --policy cost --sweep --sweep-step 0.1 --jobs 2 --json FILE

It only reads what the command wrote: nothing is re-run or re-computed but the table's
layout and the "interior" flag (the best threshold is neither the lowest nor the
highest swept).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT = [HERE / "interact_cost_sweep.json", HERE / "interact_seed1_cost_sweep.json"]
NAMES = {"bf": "BF", "bf+tp": "BF+TP", "bf+tp+oa": "BF+TP+OA", "bf+tp+oa*": "BF+TP+OA*", "bf+tp+sl": "BF+TP+SL"}


def _p(p: float) -> str:
    return f"{p:.2g}" if p < 0.001 else f"{p:.3f}"


def page(doc: dict, name: str) -> list[str]:
    sweep, comp = doc["sweep"], doc.get("policy_comparison", {})
    ths = sweep["thresholds"]
    lines = [f"## {name}: {doc['participants']} people x {doc['requests']} requests, seed {doc['seed']}", "",
             "| model | | " + " | ".join(f"{t:g}" for t in ths) + " |",
             "|:--|:--|" + "--:|" * len(ths)]
    for m, s in sweep["models"].items():
        label = NAMES.get(m, m)
        lines += [f"| {label} | success (%) | " + " | ".join(f"{100 * v:.1f}" for v in s["success_rate"]) + " |",
                  f"| {label} | time (s) | " + " | ".join(f"{v:.2f}" for v in s["time_to_handover_mean"]) + " |",
                  f"| {label} | gave up (%) | " + " | ".join(f"{100 * v:.1f}" for v in s["gave_up_share"]) + " |",
                  f"| {label} | wrong previews | " + " | ".join(f"{v:.2f}" for v in s["wrong_attempts_mean"]) + " |"]
    lines += ["", "| model | best fixed threshold | interior | fastest threshold | cost-aware: success, time (s) "
              "| best fixed: success, time (s) | time: diff (s), t, p | success: diff (points), p |",
              "|:--|--:|:--|--:|--:|--:|--:|--:|"]
    for m, s in sweep["models"].items():
        best = sweep["best"][m]
        k = ths.index(best["threshold"])
        fast = min(range(len(ths)), key=lambda i: s["time_to_handover_mean"][i])
        row = [NAMES.get(m, m), f"{best['threshold']:g} ({100 * best['success_rate']:.1f}%)",
               "yes" if 0 < k < len(ths) - 1 else "**no (an edge)**",
               f"{ths[fast]:g} ({s['time_to_handover_mean'][fast]:.2f} s, {100 * s['success_rate'][fast]:.1f}%)"]
        c = comp.get(m)
        if c and c.get("best_threshold") is not None:
            tt = {t["metric"]: t for t in c["tests"]}
            row += [f"{100 * c['cost']['success_rate']:.1f}%, {c['cost']['time_to_handover_mean']:.2f} "
                    f"+- {c['cost']['time_to_handover_se']:.2f}",
                    f"{100 * c['threshold']['success_rate']:.1f}%, {c['threshold']['time_to_handover_mean']:.2f} "
                    f"+- {c['threshold']['time_to_handover_se']:.2f}",
                    f"{tt['time_to_handover']['mean_diff']:+.2f}, {tt['time_to_handover']['statistic']:.2f}, "
                    f"{_p(tt['time_to_handover']['p'])}",
                    f"{100 * tt['success']['mean_diff']:+.1f}, {_p(tt['success']['p'])}"]
        else:
            row += ["-"] * 4
        lines.append("| " + " | ".join(row) + " |")
    return lines + [""]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("json", nargs="*", type=Path, default=DEFAULT)
    ap.add_argument("--out", type=Path, default=HERE / "interact_sweeps.md")
    args = ap.parse_args()
    lines = ["# The threshold sweeps of `mrfetch interact` and the cost-aware commit", "",
             f"Made by `python docs/results/interact_sweeps.py` from {', '.join(p.name for p in args.json)}. "
             "Time to handover: mean over people, s from speech onset, handed-over requests. Best fixed threshold: "
             "the fastest among those within one point of the sweep's best success rate "
             "(`demo.loop.interactive_sweep.best_threshold`). Tests: paired, one-tailed (cost sooner; cost more "
             "successful), n = people.", ""]
    for p in args.json:
        lines += page(json.loads(p.read_text()), p.name)
    tmp = args.out.with_name(f".{args.out.name}.tmp")
    tmp.write_text("\n".join(lines))
    tmp.replace(args.out)  # written beside, then renamed (no fusion import: this reads JSON only)
    print(args.out)


if __name__ == "__main__":
    main()
