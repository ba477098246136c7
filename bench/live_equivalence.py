"""Equivalence of ``mrfetch stream --person-model X`` + ``mrfetch live`` with
``mrfetch interact --person-model X``: the same people, seeds and model, the
outcome of every request and its time to handover compared (issue 26, point 4).

    PYTHONPATH=. python bench/live_equivalence.py [--people 3] [--requests 3] [--model bf+tp] [--out FILE]

Each person runs in real time (one ``stream`` and one ``live`` process, on
loopback); ``interact`` runs once for all of them.  Prints a row per request and
the share of equal outcomes and the median |difference| of the time to handover;
writes them as JSON (default docs/results/live_equivalence.json).  The load
average is printed before and after.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from demo.default_data import default_dataset
from demo.loop.commit_policy import ThresholdPolicy
from demo.loop.interactive import InteractConfig
from demo.loop.interactive_session import run_people
from demo.loop.fitting import fit_interactive
from fusion.data import atomic
from fusion.data.reader import read_dataset

PEOPLE = "bench.live_people:make_participant"


def _cli(*args) -> list[str]:
    return [sys.executable, "-m", "demo.cli", *args]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--people", type=int, default=3)
    ap.add_argument("--requests", type=int, default=3)
    ap.add_argument("--model", default="bf+tp")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("docs/results/live_equivalence.json"))
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}")
    tmp = Path(tempfile.mkdtemp(prefix="mrfetch-equiv-"))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [os.getcwd(), os.environ.get("PYTHONPATH")]))}
    # interact's loop in this process, as `mrfetch interact --person-model X --models M` runs it
    fitted = fit_interactive(read_dataset(default_dataset("event")), [args.model], seed=args.seed)
    runs = run_people(PEOPLE, args.people, args.seed, fitted, args.requests, {args.model: ThresholdPolicy(0.85)},
                      config=InteractConfig(seed=args.seed), progress=False)
    ref = {(o.participant_id, o.request_id): o.record() for run in runs for o in run.results[args.model]}
    live = {}
    for i in range(args.people):
        pid = f"p{31 + i:02d}"
        out = tmp / f"live_{pid}.json"
        robot = subprocess.Popen(_cli("live", "--participant", pid, "--model", args.model, "--seed", str(args.seed),
                                      "--json", str(out), "--quiet", "--wait", "30"), env=env)
        subprocess.run(_cli("stream", "--person-model", PEOPLE, "--index", str(i), "--seed", str(args.seed),
                            "--requests", str(args.requests), "--settle", "2", "--wait", "120"), check=True, env=env)
        robot.wait(timeout=120)
        for r in json.loads(out.read_text())["per_request"]:
            live[(r["participant_id"], r["request_id"])] = r
    rows, same, diffs = [], 0, []
    for key in sorted(ref):
        a, b = ref[key], live.get(key, {})
        eq = a["outcome"] == b.get("outcome")
        same += eq
        d = None
        if a.get("time_to_handover") is not None and b.get("time_to_handover") is not None:
            d = b["time_to_handover"] - a["time_to_handover"]
            diffs.append(abs(d))
        rows.append({"participant_id": key[0], "request_id": key[1], "interact": a, "live": b, "same_outcome": eq,
                     "time_to_handover_diff_s": d})
        print(f"{key[0]} r{key[1]}: interact {a['outcome']:12s} {a.get('time_to_handover')}  live "
              f"{b.get('outcome', '-'):12s} {b.get('time_to_handover')}  attempts {a['attempts']}/{b.get('attempts')}")
    share = same / len(ref) if ref else 0.0
    med = statistics.median(diffs) if diffs else None
    print(f"same outcome: {same}/{len(ref)} = {share:.1%}; median |time to handover difference|: {med}")
    print(f"load average after: {os.getloadavg()}")
    doc = {"people": args.people, "requests": args.requests, "model": args.model, "seed": args.seed,
           "same_outcome_share": share, "median_abs_time_to_handover_diff_s": med, "rows": rows,
           "load_average_after": os.getloadavg()}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_text(args.out, json.dumps(doc, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
