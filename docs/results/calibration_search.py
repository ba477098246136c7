"""Random search of the simulator's behaviour against the paper's whole BF row (BF only).

    PYTHONPATH=. python docs/results/calibration_search.py --stage 1 --count 82
    PYTHONPATH=. python docs/results/calibration_search.py --stage 2 --count 120
    PYTHONPATH=. python docs/results/calibration_search.py --stage 3 --count 60
    PYTHONPATH=. python docs/results/calibration_search.py --plot-only

Each configuration draws the parameters of its stage (STAGES, below) with the
configuration's own seed (stage seed + index; index 0 of stage 1 is the defaults),
simulates the default study (30 x 20) for seeds 0 and 1, the calibration seeds, and
evaluates BF alone (``mrfetch evaluate --models bf --jobs 1``): the first-attempt and
multiple-attempt accuracy and time, the attempts, the forced share and the mean
request duration, averaged over the two seeds.  Stage 2 narrows the ranges towards
the parameters that correlated with fewer attempts in stage 1 (fewer robot glances,
more looks at other blocks, a quicker wizard that is right more often).  Only BF is
looked at; nothing of the model is changed.

Results are appended to ``calibration_search.jsonl`` (one complete line per
configuration), and ``images/calibration_search.png`` plots the attempts against
the first-attempt time, with the paper's bands.  Two workers, about 7 s a
configuration each on a quiet 2-core machine.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import tempfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
OUT = HERE / "calibration_search.jsonl"
PLOT = HERE.parent / "images" / "calibration_search.png"
CALIBRATION_SEEDS = (0, 1)
# The paper's BF row (Tables 1 and 2), mean and SE; the attempts have no SE, 0.08 is a
# scale for the loss only (about two of our standard errors).
PAPER = {"fa": (55.83, 12.01), "ft": (24.99, 7.94), "ma": (57.38, 12.24), "mt": (25.50, 8.11), "att": (1.14, 0.08)}
LABELS = {"fa": "first: accuracy %", "ft": "first: time s", "ma": "multiple: accuracy %", "mt": "multiple: time s",
          "att": "attempts"}
WEIGHTS = ("twin", "same_colour", "robot", "previous", "guess", "other")
# Per stage: the distractor weights' ranges (head.distractor_weights, in WEIGHTS order),
# then (parameter, low, high, scale, decimals), drawn in this order.  scale "log" is
# log-uniform; a parameter ending in "_beta" draws the Beta's first shape (b = 2).
STAGE_1 = {"seed": 1000,
           "weights": ((0.05, 0.25), (0.08, 0.3), (0.05, 0.6), (0.03, 0.12), (0.0, 0.3), (0.1, 0.4)),
           "params": (("head.fixation_median", 1.6, 3.0, "lin", 2), ("head.gap_median", 0.5, 1.2, "lin", 2),
                      ("wizard.deliberation_median", 8, 22, "lin", 1), ("wizard.p_base", 0.2, 0.6, "lin", 2),
                      ("speech.first_attribute_scale", 0.25, 0.9, "lin", 2),
                      ("reaction.repeat_after", 12, 26, "lin", 1), ("reaction.forced_after", 10, 20, "lin", 1),
                      ("person.head_noise_median", 0.006, 0.04, "log", 4),
                      ("person.hand_noise_median", 0.015, 0.06, "log", 4), ("person.point_beta", 1.0, 4.0, "lin", 2),
                      ("hands.accidental_rate_speaking", 0.02, 0.12, "lin", 3), ("patterns.p_p3", 0.5, 0.9, "lin", 2))}


def narrowed(stage: dict, seed: int, weights: dict, ranges: dict, dropped: tuple) -> dict:
    """``stage`` with some weights' and parameters' ranges replaced (name -> (low, high))
    and the ``dropped`` parameters left out; the draw order is kept."""
    return {"seed": seed,
            "weights": tuple(weights.get(w, r) for w, r in zip(WEIGHTS, stage["weights"])),
            "params": tuple((name, *ranges.get(name, (lo, hi)), scale, decimals)
                            for name, lo, hi, scale, decimals in stage["params"] if name not in dropped)}


STAGES = {
    1: STAGE_1,
    # towards what correlated with fewer attempts in stage 1
    2: narrowed(STAGE_1, 5000, weights={"robot": (0.0, 0.15), "other": (0.3, 0.7)},
                ranges={"wizard.deliberation_median": (5, 14), "wizard.p_base": (0.35, 0.7),
                        "speech.first_attribute_scale": (0.2, 0.8), "reaction.repeat_after": (8, 22),
                        "reaction.forced_after": (8, 18)},
                dropped=("person.hand_noise_median", "hands.accidental_rate_speaking")),
    # The region the paper's own figures imply (docs/simulator.md): its BF makes at
    # most 0.14 extra attempts, so it commits wrongly in at most 14 % of requests, and
    # with 55.8 % right it is then forced in about half of them, in 43 s requests.
    # That is evidence which stays split for long but is seldom wrong: more identical
    # blocks (speech narrows to 2-4 of them), weaker unbiased spatial evidence (head
    # noise, per-fixation aim offsets), a slow wizard.  Drawn from stage 1's weights.
    3: {"seed": 9000, "weights": STAGE_1["weights"],
        "params": (("scene.copies", 2, 4, "int", 0), ("person.head_noise_median", 0.006, 0.08, "log", 4),
                   ("head.aim_offset_sd", 0.003, 0.04, "log", 4), ("wizard.deliberation_median", 12, 22, "lin", 1),
                   ("wizard.p_base", 0.3, 0.6, "lin", 2), ("speech.first_attribute_scale", 0.3, 0.9, "lin", 2),
                   ("reaction.repeat_after", 15, 26, "lin", 1))},
}


def sample(stage: int, index: int) -> dict:
    """The parameters of configuration ``index`` of ``stage`` ({} : the defaults)."""
    if stage == 1 and index == 0:
        return {}
    spec = STAGES[stage]
    rng = np.random.default_rng(spec["seed"] + index)
    params = {"head.distractor_weights": tuple((w, round(rng.uniform(lo, hi), 3))
                                               for w, (lo, hi) in zip(WEIGHTS, spec["weights"]))}
    for name, lo, hi, scale, decimals in spec["params"]:
        if scale == "int":  # lo..hi inclusive
            params[name] = int(rng.integers(lo, hi + 1))
            continue
        x = float(np.exp(rng.uniform(np.log(lo), np.log(hi)))) if scale == "log" else rng.uniform(lo, hi)
        params[name] = (round(x, decimals), 2.0) if name.endswith("_beta") else round(x, decimals)
    return params


def bf_row(params: dict, seed: int) -> dict:
    """BF's row on the default study of ``seed`` simulated with ``params``."""
    from demo.cli import main
    from demo.participants.simulate import simulate
    from demo.participants.simulation_config import SimulationConfig
    from fusion.data.writer import write_dataset

    cfg = SimulationConfig()
    for key, value in params.items():
        group, field = key.split(".")
        cfg = cfg.with_(**{group: replace(getattr(cfg, group), **{field: value})})
        if key == "scene.copies":  # as many blocks as the 16-cell grid holds
            cfg = cfg.with_(scene=replace(cfg.scene, n_objects=16 - 16 % value))
    dataset, truth = simulate(cfg, seed)
    durations = [r["duration"] for p in truth["participants"].values() for r in p["requests"]]
    with tempfile.TemporaryDirectory() as tmp:
        write_dataset(dataset, tmp + "/d")
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            rc = main(["evaluate", tmp + "/d", "--models", "bf", "--jobs", "1", "--json", tmp + "/r.json", "--quiet"])
        if rc != 0:
            raise RuntimeError(f"mrfetch evaluate failed (exit {rc}) for {params}, seed {seed}")
        bf = json.loads(Path(tmp, "r.json").read_text())["models"]["bf"]
    first, multi = bf["first"], bf["multiple"]
    return {"fa": first["accuracy_mean"], "ft": first["time_mean"], "forced": first["forced_share"],
            "ma": multi["accuracy_mean"], "mt": multi["time_mean"], "att": multi["attempts_mean"],
            "dur": float(np.mean(durations))}


def configuration(stage: int, index: int) -> dict:
    params = sample(stage, index)
    seeds = {s: bf_row(params, s) for s in CALIBRATION_SEEDS}
    mean = {k: float(np.mean([seeds[s][k] for s in seeds])) for k in seeds[CALIBRATION_SEEDS[0]]}
    loss = sum(((mean[k] - m) / se) ** 2 for k, (m, se) in PAPER.items())
    return {"stage": stage, "i": index, "params": params, "seeds": seeds, "mean": mean, "loss": loss,
            "in_band": [k for k in ("fa", "ft", "ma", "mt") if abs(mean[k] - PAPER[k][0]) <= PAPER[k][1]]}


def plot(rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, x in zip(axes, ("ft", "ma")):
        for stage, marker in ((1, "o"), (2, "s"), (3, "^")):
            sel = [r for r in rows if r["stage"] == stage]
            four = [len(r["in_band"]) == 4 for r in sel]
            ax.scatter([r["mean"][x] for r in sel], [r["mean"]["att"] for r in sel], marker=marker, s=22,
                       c=["tab:green" if f else "tab:gray" for f in four], alpha=0.8,
                       label=f"stage {stage} (green: accuracy and time in both protocols inside the paper's band)")
        m, se = PAPER[x]
        ax.axvspan(m - se, m + se, color="tab:blue", alpha=0.1)
        ax.axhline(PAPER["att"][0], color="tab:red", lw=1)
        default = next((r for r in rows if r["stage"] == 1 and r["i"] == 0), None)
        if default:
            ax.scatter([default["mean"][x]], [default["mean"]["att"]], marker="*", s=160, c="k", label="the defaults")
        ax.set_xlabel(f"BF {LABELS[x]} (blue: the paper's mean ± SE)")
        ax.set_ylabel("BF attempts a request (red: the paper's 1.14)")
    axes[0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"Simulator calibration search, BF only, seeds 0 and 1 ({len(rows)} configurations)")
    fig.tight_layout()
    PLOT.parent.mkdir(exist_ok=True)
    tmp = PLOT.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, PLOT)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stage", type=int, choices=sorted(STAGES), default=1)
    ap.add_argument("--start", type=int, default=0)
    ap.add_argument("--count", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--plot-only", action="store_true")
    args = ap.parse_args()
    if not args.plot_only:
        with ProcessPoolExecutor(args.workers) as ex:
            indices = range(args.start, args.start + args.count)
            for res in ex.map(configuration, [args.stage] * len(indices), indices):
                with open(OUT, "a") as fh:  # one whole line per configuration
                    fh.write(json.dumps(res) + "\n")
                m = res["mean"]
                print(f"stage {res['stage']} #{res['i']:3d} loss {res['loss']:6.2f}  first {m['fa']:.1f}% "
                      f"{m['ft']:.1f} s  multiple {m['ma']:.1f}% {m['mt']:.1f} s  attempts {m['att']:.2f}  "
                      f"forced {100 * m['forced']:.0f}%  request {m['dur']:.1f} s", flush=True)
    rows = [json.loads(line) for line in OUT.read_text().splitlines() if line.strip()]
    plot(rows)
    four = [r for r in rows if len(r["in_band"]) == 4]
    print(f"{len(rows)} configurations, {len(four)} with BF's accuracy and time inside the band in both protocols; "
          f"their attempts: {min((r['mean']['att'] for r in four), default=float('nan')):.2f} at the least; "
          f"all configurations: {min(r['mean']['att'] for r in rows):.2f} at the least")


if __name__ == "__main__":
    main()
