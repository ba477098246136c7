"""``mrfetch convert DIR OUT --to parquet|csv``: the same dataset in another storage.

``--to parquet`` stores datapoints and calibration as Parquet (the spec's "Parquet"
section; objects stay CSV), which reads several times faster than CSV; ``--to csv``
writes every table as CSV again (``--gzip`` compresses them).  DIR is validated
first; OUT is written beside and renamed into place, then read back and compared
with DIR (values and row order), so a finished OUT always holds exactly DIR's data.
Other files of DIR (a simulator's truth.json) are copied as they are.
"""
from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

from fusion.data import schema
from fusion.data.dataset import Dataset
from fusion.data.parquet import PARQUET_FILES, write_parquet
from fusion.data.parquet import SUFFIX as PARQUET_SUFFIX
from fusion.data.reader import inspect_dataset
from fusion.data.writer import write_dataset

FORMATS = ("parquet", "csv")


def add_arguments(parser) -> None:
    parser.add_argument("folder", metavar="DIR", help="dataset folder to convert (mrfetch-dataset/1)")
    parser.add_argument("out", metavar="OUT", type=Path, help="new dataset folder (must not exist yet)")
    parser.add_argument("--to", choices=FORMATS, required=True,
                        help="parquet: datapoints and calibration as Parquet ; csv: every table as CSV")
    parser.add_argument("--gzip", action="store_true", help="with --to csv: gzip every CSV file")


def _error(msg: str) -> int:
    print(f"mrfetch convert: error: {msg}", file=sys.stderr)
    return 2


def _dataset_files() -> set[str]:
    names = {"meta.json"}
    for name in schema.FILES:
        names |= {f"{name}.csv", f"{name}.csv.gz", f"{name}{PARQUET_SUFFIX}"}
    return names


def write_converted(dataset: Dataset, folder: Path, to: str, gzip: bool = False) -> None:
    """Write ``dataset`` into the (new, empty) ``folder`` in the storage ``to``."""
    if to == "csv":
        write_dataset(dataset, folder, compress=gzip)
        return
    # meta.json and objects.csv by the CSV writer (it needs a datapoints table: none yet),
    # then the Parquet tables in place of the CSV ones.
    empty = dataset.datapoints.take(slice(0, 0))
    write_dataset(Dataset(dataset.meta, dataset.objects, empty, None), folder)
    (folder / "datapoints.csv").unlink()
    for name in PARQUET_FILES:
        table = getattr(dataset, name)
        if table is not None:
            write_parquet(table, name, folder / f"{name}{PARQUET_SUFFIX}")


def run(args) -> int:
    if args.gzip and args.to != "csv":
        return _error("--gzip is only used with --to csv")
    out: Path = args.out
    if out.exists():
        return _error(f"{out} exists; choose a new folder (convert never overwrites)")
    dataset, problems = inspect_dataset(args.folder)
    if dataset is None:
        print(f"mrfetch convert: {args.folder} is not a valid dataset:", file=sys.stderr)
        for line in problems:
            print(f"  {line}", file=sys.stderr)
        return 2
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        write_converted(dataset, tmp, args.to, args.gzip)
        known = _dataset_files()
        for extra in sorted(Path(args.folder).iterdir()):
            if extra.is_file() and extra.name not in known and not extra.name.startswith("."):
                shutil.copy2(extra, tmp / extra.name)
        back, problems = inspect_dataset(tmp)
        if back is None or not back.equals(dataset):
            detail = f": {problems[0]}" if problems else ""
            return _error(f"the converted dataset does not read back equal to {args.folder}{detail}")
        tmp.rename(out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    sizes = {p.name: p.stat().st_size for p in out.iterdir()}
    print(f"{args.folder} -> {out} ({args.to}): " + ", ".join(
        f"{k} {v / 1e6:.1f} MB" for k, v in sorted(sizes.items()) if k in _dataset_files()))
    return 0
