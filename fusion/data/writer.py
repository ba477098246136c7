"""Writer of ``mrfetch-dataset/1`` folders (docs/dataset.md).

Writing is deterministic: the same Dataset gives the same bytes (columns in
schema order, floats in shortest round-trip form, gzip with mtime 0 and no
file name in the header).  The folder is built as a temporary sibling and
renamed into place when complete (:mod:`fusion.data.atomic`), so a reader, or
the next run after a killed one, finds no folder, the old one or the whole new
one, never half a dataset.
"""
from __future__ import annotations

import gzip
import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from fusion.data import schema
from fusion.data.atomic import remove_temporaries, replacing_folder
from fusion.data.dataset import Dataset, Table
from fusion.data.schema import COLUMNS, MISSING_BOOL, SCHEMA

CHUNK_ROWS = 65536  # rows formatted at a time: bounds memory, keeps numpy batches large
GZIP_LEVEL = 6


def _quote(value: str) -> str:
    if any(c in value for c in ',"\r\n'):
        return '"' + value.replace('"', '""') + '"'
    return value


def _format_column(values: np.ndarray, kind: str) -> list[str]:
    if kind == "float":
        a = np.asarray(values, dtype=np.float64)
        out = list(map(float.__repr__, a.tolist()))
        for i in np.flatnonzero(np.isnan(a)).tolist():
            out[i] = ""
        return out
    if kind == "bool":
        a = np.asarray(values).astype(np.int64)
        if a.size and (a.min() < MISSING_BOOL or a.max() > 1):
            raise ValueError("boolean column holds a value other than 0, 1 or MISSING_BOOL")
        return np.array(["", "0", "1"], dtype=object)[a + 1].tolist()
    if kind == "int":
        return list(map(str, np.asarray(values, dtype=np.int64).tolist()))
    # str (and extra columns of any dtype): quote where RFC 4180 needs it
    vals = [v if isinstance(v, str) else ("" if v is None else str(v)) for v in np.asarray(values, dtype=object).tolist()]
    cache = {v: _quote(v) for v in set(vals)}
    return list(map(cache.__getitem__, vals))


def _extra_kind(values: np.ndarray) -> str:
    k = np.asarray(values).dtype.kind
    return {"f": "float", "i": "int", "u": "int", "b": "int"}.get(k, "str")


def _csv_bytes_chunks(table: Table, name: str):
    decl = COLUMNS[name]
    for col, _, required in decl:
        if required and col not in table:
            raise ValueError(f"cannot write {name}.csv: required column {col!r} missing from the table")
    cols = [(col, kind) for col, kind, _ in decl if col in table]
    known = {c for c, _ in cols}
    cols += [(col, _extra_kind(table[col])) for col in table.columns if col not in known]
    yield (",".join(_quote(c) for c, _ in cols) + "\n").encode("utf-8")
    n = len(table)
    for a in range(0, n, CHUNK_ROWS):
        b = min(n, a + CHUNK_ROWS)
        strs = [_format_column(table[col][a:b], kind) for col, kind in cols]
        yield ("\n".join(map(",".join, zip(*strs))) + "\n").encode("utf-8")


def _write_csv(table: Table, name: str, path: Path) -> None:
    with open(path, "wb") as raw:
        if path.name.endswith(".gz"):
            with gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0, compresslevel=GZIP_LEVEL) as gz:
                for chunk in _csv_bytes_chunks(table, name):
                    gz.write(chunk)
        else:
            for chunk in _csv_bytes_chunks(table, name):
                raw.write(chunk)


def _check_replaceable(folder: Path) -> None:
    """``folder`` may be replaced by a dataset: absent, empty, or a dataset folder."""
    if not folder.exists():
        return
    if not folder.is_dir():
        raise ValueError(f"cannot write a dataset to {folder}: it is a file; choose a folder path")
    if (folder / "meta.json").is_file() or not any(folder.iterdir()):
        return
    raise ValueError(f"cannot write a dataset to {folder}: it holds files but no meta.json, so it is not a "
                     "dataset folder this writer may replace; choose a new or empty folder")


def write_dataset(dataset: Dataset, folder, *, compress: bool | set[str] = False,
                  extra: Mapping[str, str] | None = None) -> Path:
    """Write ``dataset`` as a ``mrfetch-dataset/1`` folder and return its path.
    ``compress``: True gzips every CSV, or a set of file names (``{"datapoints"}``)
    to gzip only those.  ``extra``: more text files to put in the folder (name ->
    text, e.g. the simulator's truth.json), written with the dataset.

    All or nothing: the files are written into a temporary sibling folder that is
    renamed to ``folder`` when complete.  An existing ``folder`` must be empty or a
    dataset folder (it holds a meta.json); it is replaced whole, its other files
    included, so it holds exactly this dataset.  Anything else is refused with a
    ValueError before writing.  Temporaries of ``folder`` left by a writer that was
    killed are removed.  The content is not validated: use :func:`read_dataset`
    to check it."""
    folder = Path(folder)
    if compress is True:
        packed = set(schema.FILES)
    elif compress is False:
        packed = set()
    else:
        packed = set(compress)
        unknown = packed - set(schema.FILES)
        if unknown:
            raise ValueError(f"compress names unknown files {sorted(unknown)}; choose from {schema.FILES}")
    meta = dict(dataset.meta)
    if meta.get("schema", SCHEMA) != SCHEMA:
        raise ValueError(f"dataset meta names schema {meta['schema']!r}; this writer writes {SCHEMA!r}")
    meta = {"schema": SCHEMA, **meta}
    extra = dict(extra or {})
    taken = {"meta.json"} | {f"{n}.csv{gz}" for n in schema.FILES for gz in ("", ".gz")}
    clash = sorted(set(extra) & taken)
    if clash or any(Path(n).name != n or n.startswith(".") for n in extra):
        raise ValueError(f"extra file names must be plain names other than the dataset's files, got {sorted(extra)}")
    _check_replaceable(folder)
    remove_temporaries(folder)
    tables = {"objects": dataset.objects, "datapoints": dataset.datapoints, "calibration": dataset.calibration}
    with replacing_folder(folder) as tmp:
        (tmp / "meta.json").write_text(json.dumps(meta, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
        for name, table in tables.items():
            if table is not None:
                _write_csv(table, name, tmp / (f"{name}.csv.gz" if name in packed else f"{name}.csv"))
        for name, text in extra.items():
            (tmp / name).write_text(text, encoding="utf-8")
    return folder
