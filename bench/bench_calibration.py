"""Calibration speed: predict on 100k rows per modality, against sklearn's own
SVR.predict (one per output coordinate) as the baseline, plus fit and
leave-one-point-out time of one participant.

    PYTHONPATH=. python bench/bench_calibration.py [--rows 100000] [--dataset FOLDER] [--gamma G] [--all-rows]

Without --dataset, a synthetic 60 Hz calibration of one person (14 points,
1.95 s each, head angles and finger directions distorted by a bias) is used.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from fusion.data import Table
from fusion.filter.calibration import INPUT_COLUMNS, MODALITIES, Calibration, CalibrationConfig, loo_report

HEAD = np.array([-0.72, 0.0, 0.42])
TIP = {"left": np.array([-0.55, 0.18, 0.25]), "right": np.array([-0.55, -0.18, 0.25])}


def synthetic_calibration(rng: np.random.Generator, rate_hz: float = 60.0) -> Table:
    xs, ys = np.linspace(-0.2, 0.2, 3), np.linspace(-0.26, 0.26, 5)
    points = np.array([(x, y) for x in xs for y in ys])[:14]
    t = np.arange(0.0, 1.95, 1.0 / rate_hz)
    n = t.size
    parts = []
    for m in MODALITIES:
        for k, p in enumerate(points):
            origin = (HEAD if m == "head" else TIP[m]) + 0.003 * rng.standard_normal((n, 3))
            d = np.append(p, 0.0) - origin
            elev = np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1])) + 0.06 + 0.003 * rng.standard_normal(n)
            azim = np.arctan2(d[:, 1], d[:, 0]) * 0.9 - 0.05 + 0.003 * rng.standard_normal(n)
            cols = {c: np.full(n, np.nan) for c in INPUT_COLUMNS["rich"]["left"] + INPUT_COLUMNS["rich"]["right"]}
            cols |= {"head_x": origin[:, 0], "head_y": origin[:, 1], "head_z": origin[:, 2],
                     "head_roll": 0.02 * rng.standard_normal(n), "head_pitch": -elev, "head_yaw": azim}
            if m != "head":
                cols |= {f"{m}_tip_{a}": origin[:, i] for i, a in enumerate("xyz")}
                u = [np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)]
                cols |= {f"{m}_dir_{a}": u[i] for i, a in enumerate("xyz")}
                cols |= {"head_pitch": np.full(n, 0.5), "head_yaw": np.zeros(n)}
            cols |= {"participant_id": np.full(n, "p00", object), "modality": np.full(n, m, object),
                     "point_id": np.full(n, f"c{k:02d}", object), "point_x": np.full(n, p[0]),
                     "point_y": np.full(n, p[1]), "t": t}
            parts.append(cols)
    return Table({c: np.concatenate([q[c] for q in parts]) for c in parts[0]})


def best_of(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=100_000)
    ap.add_argument("--dataset", help="use the first participant's calibration of this dataset folder")
    ap.add_argument("--gamma", type=float, default=CalibrationConfig().gamma)
    ap.add_argument("--all-rows", action="store_true", help="also time max_train_per_point=None")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    if args.dataset:
        from fusion.data.reader import read_dataset

        ds = read_dataset(args.dataset)
        table = ds.calibration_of(ds.participants[0])
    else:
        table = synthetic_calibration(rng)
    for inputs in ("paper", "rich"):
        for max_per_point in (25, None) if args.all_rows else (25,):
            config = CalibrationConfig(inputs=inputs, gamma=args.gamma, max_train_per_point=max_per_point)
            fit_s = best_of(lambda: Calibration(config).fit(table, "p00"))
            cal = Calibration(config).fit(table, "p00")
            loo_s = best_of(lambda: loo_report(table, config), repeat=1)
            print(f"inputs={inputs} gamma={config.gamma:g} max_train_per_point={max_per_point}: fit {fit_s * 1e3:.0f} ms, "
                  f"leave-one-point-out {loo_s:.2f} s (3 modalities x 14 refits)")
            for m in MODALITIES:
                # 100k query rows drawn from the calibration rows plus jitter.
                src = table.take(table["modality"] == m)
                pick = rng.integers(0, len(src), args.rows)
                cols = {c: src[c][pick] + 0.002 * rng.standard_normal(args.rows) for c in INPUT_COLUMNS[inputs][m]}
                X = np.stack([cols[c] for c in INPUT_COLUMNS[inputs][m]], axis=1)
                ours = best_of(lambda: cal.predict(m, cols))
                svrs = cal.estimators_[m]
                base = best_of(lambda: [s.predict(X) for s in svrs])
                n_sv = cal._maps[m].support_vectors.shape[0]
                print(f"  {m:<5} {n_sv:4d} support vectors: predict {args.rows} rows {ours:.3f} s; "
                      f"sklearn SVR.predict x2 {base:.3f} s; ratio sklearn/ours {base / ours:.1f}x")


if __name__ == "__main__":
    main()
