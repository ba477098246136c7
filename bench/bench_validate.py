"""Time reading + validating (and writing) a large ``mrfetch-dataset/1`` dataset.

    PYTHONPATH=. python bench/bench_validate.py                 # synthesise ~1.5M rows (60 Hz scale)
    PYTHONPATH=. python bench/bench_validate.py --rows 300000   # smaller
    PYTHONPATH=. python bench/bench_validate.py DIR             # an existing dataset folder

Baselines, run in the same process: a bare ``csv.reader`` pass over the same
CSV files (the floor for any csv-module reader) and, for writing, ``csv.writer``
of the same rows as Python values.
"""
from __future__ import annotations

import argparse
import csv
import gzip
import io
import tempfile
import time
from pathlib import Path

import numpy as np

from fusion.data.reader import inspect_dataset
from fusion.data.writer import write_dataset
from tests.random_dataset import random_dataset


def _csv_floor(folder: Path) -> int:
    rows = 0
    for path in sorted(folder.glob("*.csv*")):
        data = path.read_bytes()
        if path.name.endswith(".gz"):
            data = gzip.decompress(data)
        for _ in csv.reader(io.StringIO(data.decode("utf-8"), newline="")):
            rows += 1
    return rows


def _csv_writer_baseline(dataset, folder: Path) -> None:
    for name, table in (("objects", dataset.objects), ("datapoints", dataset.datapoints),
                        ("calibration", dataset.calibration)):
        cols = list(table.columns)
        with open(folder / f"{name}.csv", "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(cols)
            w.writerows(zip(*(table[c].tolist() for c in cols)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", nargs="?", help="existing dataset folder (default: synthesise one)")
    ap.add_argument("--rows", type=int, default=1_500_000, help="datapoint rows to synthesise")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--decimals", type=int, default=4,
                    help="round synthesised sensor values like the simulator does (-1: full precision)")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        if args.folder:
            folder = Path(args.folder)
        else:
            per_request = 600  # 10 s at 60 Hz
            requests = 20
            participants = max(1, round(args.rows / (per_request * requests)))
            ds = random_dataset(np.random.default_rng(args.seed), participants=participants, objects=16,
                                requests=requests, rows_per_request=per_request, calibration_rows=14 * 3 * 20,
                                decimals=None if args.decimals < 0 else args.decimals, tricky_text=False)
            folder = Path(tmp) / "ds"
            t0 = time.perf_counter()
            write_dataset(ds, folder)
            t_write = time.perf_counter() - t0
            base = Path(tmp) / "baseline"
            base.mkdir()
            t0 = time.perf_counter()
            _csv_writer_baseline(ds, base)
            t_write_base = time.perf_counter() - t0
            n = len(ds.datapoints)
            print(f"write_dataset: {n} datapoint rows in {t_write:.2f} s ({n / t_write:,.0f} rows/s); "
                  f"csv.writer baseline {t_write_base:.2f} s; ratio {t_write / t_write_base:.2f}")
            del ds

        t0 = time.perf_counter()
        floor_rows = _csv_floor(folder)
        t_floor = time.perf_counter() - t0
        t0 = time.perf_counter()
        dataset, problems = inspect_dataset(folder)
        t_read = time.perf_counter() - t0
        if dataset is None:
            print("\n".join(problems[:20]))
            raise SystemExit("dataset is not valid")
        n = len(dataset.datapoints)
        size = sum(p.stat().st_size for p in folder.iterdir()) / 1e6
        print(f"read+validate: {n} datapoint rows ({size:.0f} MB on disk) in {t_read:.2f} s "
              f"({n / t_read:,.0f} rows/s)")
        print(f"csv.reader floor: {floor_rows} rows in {t_floor:.2f} s; ratio read+validate / floor "
              f"{t_read / t_floor:.2f}")


if __name__ == "__main__":
    main()
