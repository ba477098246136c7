"""Time reading + validating (and writing) a large ``mrfetch-dataset/1`` dataset.

    PYTHONPATH=. python bench/bench_validate.py DIR             # an existing dataset folder
    PYTHONPATH=. python bench/bench_validate.py --hz60          # the default 60 Hz study
    PYTHONPATH=. python bench/bench_validate.py --rows 300000   # synthesise a random dataset

Each variant runs in a fresh process (bench/measure.py), which reports its wall
time, CPU time and peak memory:

* ``inspect_dataset`` as ``mrfetch validate`` runs it: the columnar fast path where
  pyarrow is installed (``mrfetch[parquet]``), else the careful parser;
* the baseline in the same run: ``inspect_dataset(fast=False)``, every file by the
  careful line-by-line parser (the reader before the fast path);
* the same dataset converted to Parquet (``mrfetch convert --to parquet``) and read,
  where pyarrow is installed;
* a bare ``csv.reader`` pass over the CSV files (the floor of any csv-module reader).

Without DIR it synthesises a random valid dataset (``--rows``; values rounded to
4 decimals like the simulator's) and also times ``write_dataset`` against
``csv.writer`` of the same rows.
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

from bench.measure import in_child, load
from demo.cli.main import main as mrfetch
from fusion.data.reader import inspect_dataset
from fusion.data.writer import write_dataset
from tests.random_dataset import random_dataset


def csv_floor(folder: str) -> int:
    rows = 0
    for path in sorted(Path(folder).glob("*.csv*")):
        data = path.read_bytes()
        if path.name.endswith(".gz"):
            data = gzip.decompress(data)
        for _ in csv.reader(io.StringIO(data.decode("utf-8"), newline="")):
            rows += 1
    return rows


def read(folder: str, fast: bool = True) -> tuple[int, int]:
    """(datapoint rows, problems) of inspect_dataset: the value the child sends back."""
    dataset, problems = inspect_dataset(folder, fast=fast)
    return (len(dataset.datapoints) if dataset is not None else 0), len(problems)


def convert(folder: str, out: str) -> int:
    return mrfetch(["convert", folder, out, "--to", "parquet"])


def _csv_writer_baseline(dataset, folder: Path) -> None:
    for name, table in (("objects", dataset.objects), ("datapoints", dataset.datapoints),
                        ("calibration", dataset.calibration)):
        cols = list(table.columns)
        with open(folder / f"{name}.csv", "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(cols)
            w.writerows(zip(*(table[c].tolist() for c in cols)))


def _line(label: str, wall: float, cpu: float, peak: float, extra: str = "") -> None:
    print(f"  {label:<34} wall {wall:7.2f} s  cpu {cpu:7.2f} s  peak {peak:7.0f} MB  {extra}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", nargs="?", help="existing dataset folder (default: synthesise one)")
    ap.add_argument("--hz60", action="store_true", help="the default 60 Hz study (generated on first use)")
    ap.add_argument("--rows", type=int, default=1_500_000, help="datapoint rows to synthesise")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--decimals", type=int, default=4,
                    help="round synthesised sensor values like the simulator does (-1: full precision)")
    ap.add_argument("--no-baseline", action="store_true", help="skip the careful-parser and csv.reader baselines")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        if args.hz60:
            from demo.default_data import default_dataset

            folder = default_dataset("60")
        elif args.folder:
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
        folder = str(folder)
        size = sum(p.stat().st_size for p in Path(folder).iterdir() if p.suffix in (".csv", ".gz")) / 1e6
        print(f"{folder}: {size:.0f} MB of CSV; "
              f"load average {load()} (1/5/15 min) at the start")
        wall, cpu, peak, (n, bad) = in_child("bench.bench_validate:read", folder)
        if bad:
            raise SystemExit(f"{folder} is not a valid dataset ({bad} problems)")
        _line("inspect_dataset (mrfetch validate)", wall, cpu, peak, f"{n / wall:,.0f} rows/s")
        if not args.no_baseline:
            bw, bc, bp, _ = in_child("bench.bench_validate:read", folder, fast=False)
            _line("baseline: careful parser only", bw, bc, bp, f"x{bw / wall:.2f} wall, x{bc / cpu:.2f} cpu")
        pq = str(Path(tmp) / "parquet")
        cw, cc, cp, _ = in_child("bench.bench_validate:convert", folder, pq)
        _line("mrfetch convert --to parquet", cw, cc, cp)
        pw, pc, pp, _ = in_child("bench.bench_validate:read", pq)
        psize = sum(p.stat().st_size for p in Path(pq).iterdir()) / 1e6
        _line(f"inspect_dataset of Parquet ({psize:.0f} MB)", pw, pc, pp, f"x{wall / pw:.2f} of CSV wall")
        if not args.no_baseline:
            fw, fc, fp, rows = in_child("bench.bench_validate:csv_floor", folder)
            _line("csv.reader floor", fw, fc, fp, f"{rows} rows; read+validate / floor x{wall / fw:.2f}")
        print(f"load average {load()} at the end")


if __name__ == "__main__":
    main()
