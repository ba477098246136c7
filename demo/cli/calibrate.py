"""``mrfetch calibrate DATASET``: each participant's leave-one-point-out
calibration error per modality, in cm, and which modalities fall back to the
geometric rays."""
from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np

from demo.cli.args import read_dataset_arg
from fusion.data import atomic
from fusion.evaluation.report import is_finite, nan_to_none
from fusion.filter.calibration import INPUTS, MODALITIES, CalibrationConfig, loo_report


def _max_per_point(text: str) -> int | None:
    if text == "all":
        return None
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive int or 'all', got {text!r}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = CalibrationConfig()
    parser.add_argument("dataset", metavar="DATASET", help="dataset folder (mrfetch-dataset/1)")
    parser.add_argument("--inputs", choices=INPUTS, default=d.inputs,
                        help="SVR inputs: paper = head angles / finger direction; rich = also head / fingertip position")
    parser.add_argument("--json", metavar="OUT", type=Path, help="also write the results as JSON to OUT")
    parser.add_argument("--C", type=float, default=d.C, help=f"SVR C (default {d.C:g}, the paper's)")
    parser.add_argument("--gamma", type=float, default=d.gamma, help=f"RBF gamma (default {d.gamma:g}, the paper's)")
    parser.add_argument("--epsilon", type=float, default=d.epsilon, help=f"SVR epsilon in metres (default {d.epsilon:g})")
    parser.add_argument("--skip", type=float, default=d.skip_s, dest="skip_s",
                        help=f"seconds ignored at the start of each point (default {d.skip_s:g})")
    parser.add_argument("--max-train-per-point", type=_max_per_point, default=d.max_train_per_point,
                        help=f"training rows per point, or 'all' (default {d.max_train_per_point})")


def _fmt(v: float) -> str:
    return f"{v:5.2f}" if is_finite(v) else "    -"


def summarise(per_participant: dict[str, dict]) -> dict[str, dict]:
    """Mean and sd over participants of each modality's error_cm and geometry_cm
    (participants whose value is NaN left out; sd with ddof=1)."""
    out = {}
    for m in MODALITIES:
        row = {}
        for key in ("error_cm", "geometry_cm"):
            v = np.array([r[m][key] for r in per_participant.values()], dtype=float)
            v = v[np.isfinite(v)]
            row[key] = {
                "mean": float(v.mean()) if v.size else math.nan,
                "sd": float(v.std(ddof=1)) if v.size > 1 else math.nan,
                "n": int(v.size),
            }
        out[m] = row
    return out


def run(args: argparse.Namespace) -> int:
    try:
        config = CalibrationConfig(C=args.C, gamma=args.gamma, epsilon=args.epsilon, skip_s=args.skip_s,
                                   inputs=args.inputs, max_train_per_point=args.max_train_per_point)
    except ValueError as e:
        print(f"mrfetch calibrate: {e}")
        return 2
    dataset = read_dataset_arg(args.dataset, "calibrate")
    if dataset is None:
        return 2
    participants = dataset.participants
    if dataset.calibration is None:
        print(f"{args.dataset}: no calibration.csv; every modality of every participant falls back to the "
              "geometric facing / finger ray on the table, and no error can be measured without known points")
    per = {pid: loo_report(dataset.calibration_of(pid), config, pid) for pid in participants}

    print(f"leave-one-point-out error in cm, inputs={config.inputs} (C={config.C:g}, gamma={config.gamma:g}, "
          f"epsilon={config.epsilon:g} m, skip {config.skip_s:g} s, max {config.max_train_per_point} rows/point)")
    print(f"{'participant':<14}" + "".join(f"{m + ' svr':>11}{m + ' geo':>11}" for m in MODALITIES) + "  notes")
    fallbacks = []
    for pid, rep in per.items():
        notes = []
        for m in MODALITIES:
            if rep[m]["fallback"]:
                fallbacks.append({"participant_id": pid, "modality": m, "n_points": rep[m]["n_points"]})
                notes.append(f"{m}: geometry ({rep[m]['n_points']} points)")
        cells = "".join(f"{_fmt(rep[m]['svr_cm']):>11}{_fmt(rep[m]['geometry_cm']):>11}" for m in MODALITIES)
        print(f"{pid:<14}{cells}  {'; '.join(notes)}")
    summary = summarise(per)
    print("mean +- sd over participants (error used: svr, or geometry where it falls back):")
    for m in MODALITIES:
        e, g = summary[m]["error_cm"], summary[m]["geometry_cm"]
        print(f"  {m:<6} {_fmt(e['mean'])} +- {_fmt(e['sd'])} cm (n={e['n']})   "
              f"geometry {_fmt(g['mean'])} +- {_fmt(g['sd'])} cm (n={g['n']})")
    if fallbacks:
        print(f"{len(fallbacks)} participant-modalities fall back to geometry: "
              + ", ".join(f"{f['participant_id']}/{f['modality']}" for f in fallbacks))
    if args.json is not None:
        doc = {"dataset": str(args.dataset), "config": asdict(config), "participants": per,
               "summary": summary, "fallbacks": fallbacks}
        atomic.write_text(args.json, json.dumps(nan_to_none(doc), indent=2) + "\n")
    return 0
