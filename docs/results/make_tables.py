"""Tables 1 and 2 over simulator seeds: every model and protocol, mean and sd
across seeds plus each seed's value, beside the paper's numbers.

    PYTHONPATH=. python docs/results/make_tables.py [--seeds 0 1 2 3 4] [--jobs 2] [--null]
                                                    [--models bf,bf+tp,bf+tp+oa,bf+tp+oa*]

For each seed S it evaluates the default simulated study of that seed
(``default_dataset(seed=S)``, cached like the default data) and writes
``docs/results/seed{S}.json`` (``mrfetch evaluate --json``); with ``--null``
also the study simulated with the timing link removed
(``docs/results/null_seed{S}.json``).  Then it writes ``seeds.json`` and
``seeds.md`` (the tables, Markdown) from those files.  ``--tables-only``
rebuilds the tables from the JSON files already there.  ``--models`` is passed to
``mrfetch evaluate`` (default: its default, the paper's three models).  Every model
found in the JSON files gets a row, in the order of ``mrfetch evaluate``.
"""
from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from demo.cli import main as mrfetch
from demo.cache import cache_dir
from demo.default_data import default_dataset
from demo.participants.simulate import simulate_to
from demo.participants.simulation_config import SimulationConfig

HERE = Path(__file__).resolve().parent
# Sibirtseva et al. 2019, Tables 1 and 2: (time s, SE), (accuracy %, SE), attempts
PAPER = {
    "first": {"bf": ((24.99, 7.94), (55.83, 12.01), 1.0), "bf+tp": ((15.32, 3.08), (68.45, 5.73), 1.0),
              "bf+tp+oa": ((13.41, 2.93), (76.58, 5.65), 1.0)},
    "multiple": {"bf": ((25.50, 8.11), (57.38, 12.24), 1.14), "bf+tp": ((18.85, 3.73), (86.22, 4.34), 2.58),
                 "bf+tp+oa": ((18.92, 3.70), (89.16, 4.28), 2.63)},
}
NAMES = {"bf": "BF", "bf+tp": "BF+TP", "bf+tp+oa": "BF+TP+OA", "bf+tp+oa*": "BF+TP+OA*"}
PROTOCOLS = {"first": "first attempt", "multiple": "multiple attempts"}
METRICS = (("time_mean", "Time (s)", "{:.2f}"), ("accuracy_mean", "Accuracy (%)", "{:.2f}"),
           ("attempts_mean", "# Attempts", "{:.2f}"), ("forced_share", "Forced (%)", "{:.1f}"))


def evaluate(folder: Path, out: Path, jobs: int, models: str | None = None) -> None:
    rc = mrfetch(["evaluate", str(folder), "--jobs", str(jobs), "--json", str(out), "--quiet",
                  *(["--models", models] if models else [])])
    if rc != 0:
        raise SystemExit(f"mrfetch evaluate {folder} failed with exit status {rc}")


def summarise(docs: dict[int, dict]) -> dict:
    """{model: {protocol: {metric: {"mean", "sd", "seeds": {seed: value}}}}} across seeds."""
    models = [m for m in next(iter(docs.values()))["models"]]
    out = {}
    for m in models:
        out[m] = {}
        for proto in PROTOCOLS:
            out[m][proto] = {}
            for key, _, _ in METRICS:
                scale = 100.0 if key == "forced_share" else 1.0
                vals = {s: scale * d["models"][m][proto][key] for s, d in docs.items()}
                x = np.array(list(vals.values()), dtype=float)
                out[m][proto][key] = {"mean": float(x.mean()), "sd": float(x.std(ddof=1)) if len(x) > 1 else 0.0,
                                      "seeds": vals}
    return out


def markdown(summary: dict, seeds: list[int], title: str) -> str:
    lines = [f"### {title}", "",
             (f"Mean ± sd across seeds {', '.join(map(str, seeds))} (each seed: 30 participants x 20 requests, "
              "leave one participant out); per seed in brackets. Paper: mean ± SE (Tables 1 and 2)."), ""]
    for proto, pname in PROTOCOLS.items():
        head = ["Model", "Time (s), ours", "Time (s), paper", "Accuracy, ours", "Accuracy, paper"]
        if proto == "multiple":
            head += ["# Attempts, ours", "# Attempts, paper"]
        head += ["Forced, ours"]
        lines += [f"**{pname.capitalize()}**", "", "| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
        for m, protos in summary.items():
            s = protos[proto]
            paper = PAPER[proto].get(m)

            def cell(key, fmt, pct="", s=s):
                v = s[key]
                per = ", ".join(fmt.format(v["seeds"][k]) for k in seeds)
                return f"{fmt.format(v['mean'])}{pct} ± {fmt.format(v['sd'])} [{per}]"

            row = [NAMES.get(m, m), cell("time_mean", "{:.2f}"),
                   f"{paper[0][0]:.2f} ± {paper[0][1]:.2f}" if paper else "",
                   cell("accuracy_mean", "{:.1f}", "%"),
                   f"{paper[1][0]:.2f}% ± {paper[1][1]:.2f}%" if paper else ""]
            if proto == "multiple":
                row += [cell("attempts_mean", "{:.2f}"), f"{paper[2]:.2f}" if paper else ""]
            row += [cell("forced_share", "{:.1f}", "%")]
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
    return "\n".join(lines)


def significant_tests(docs: dict[int, dict]) -> list[str]:
    """The paired t-tests per seed: one line per comparison and protocol, p per seed."""
    seeds = sorted(docs)
    keys = [(t["a"], t["b"], t["protocol"], t["metric"]) for t in docs[seeds[0]]["tests"]]
    lines = ["| Comparison | Protocol | Metric | p per seed | p < 0.05 in |", "| --- | --- | --- | --- | --- |"]
    for a, b, proto, metric in keys:
        ps = []
        for s in seeds:
            t = next(t for t in docs[s]["tests"] if (t["a"], t["b"], t["protocol"], t["metric"]) == (a, b, proto,
                                                                                                 metric))
            ps.append(t["p"])
        sig = sum(p is not None and p < 0.05 for p in ps)
        alt = next(t["alternative"] for t in docs[seeds[0]]["tests"]
                   if (t["a"], t["b"], t["protocol"], t["metric"]) == (a, b, proto, metric))
        cmp = f"{NAMES.get(b, b)} {'>' if alt == 'greater' else '<'} {NAMES.get(a, a)}"  # H1: b beats a
        lines.append(f"| {cmp} | {proto} | {metric} | {', '.join('-' if p is None else f'{p:.2g}' for p in ps)} | "
                     f"{sig} of {len(ps)} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--null", action="store_true", help="also evaluate the null-check studies")
    ap.add_argument("--tables-only", action="store_true", help="only rebuild the tables from the JSON files")
    ap.add_argument("--models", default=None,
                    help="comma-separated models for mrfetch evaluate (default: its default, the paper's three)")
    args = ap.parse_args()
    kinds = [("seed", "Tables 1 and 2 on the simulator's default study")]
    if args.null:
        kinds.append(("null_seed", "Null check: the timing link removed (--no-timing-link)"))
    doc_all, text = {}, []
    for prefix, title in kinds:
        for s in args.seeds:
            out = HERE / f"{prefix}{s}.json"
            if not args.tables_only:
                if prefix == "seed":
                    evaluate(default_dataset(seed=s), out, args.jobs, args.models)
                else:
                    with tempfile.TemporaryDirectory(dir=cache_dir()) as tmp:
                        folder = simulate_to(Path(tmp) / "null", SimulationConfig(timing_link=False), s)
                        evaluate(folder, out, args.jobs, args.models)
        docs = {s: json.loads((HERE / f"{prefix}{s}.json").read_text()) for s in args.seeds}
        summary = summarise(docs)
        doc_all[prefix] = {"seeds": args.seeds, "summary": summary}
        text += [markdown(summary, args.seeds, title), "Paired one-tailed t-tests, per seed:", "",
                 *significant_tests(docs), ""]
    tmp = HERE / "seeds.json.tmp"
    tmp.write_text(json.dumps(doc_all, indent=2) + "\n")
    os.replace(tmp, HERE / "seeds.json")
    tmp = HERE / "seeds.md.tmp"
    tmp.write_text("\n".join(text))
    os.replace(tmp, HERE / "seeds.md")
    print("\n".join(text))


if __name__ == "__main__":
    main()
