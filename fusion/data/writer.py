"""Writer of ``mrfetch-dataset/1`` folders (docs/dataset.md).

Writing is deterministic: the same Dataset gives the same bytes (columns in
schema order, floats in shortest round-trip form, gzip with mtime 0 and no
file name in the header).  Each file is written beside its final name and then
renamed, so a reader never sees half a file.
"""
from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np

from fusion.data import schema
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
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "wb") as raw:
        if path.name.endswith(".gz"):
            with gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0, compresslevel=GZIP_LEVEL) as gz:
                for chunk in _csv_bytes_chunks(table, name):
                    gz.write(chunk)
        else:
            for chunk in _csv_bytes_chunks(table, name):
                raw.write(chunk)
    tmp.replace(path)


def write_dataset(dataset: Dataset, folder, *, compress: bool | set[str] = False) -> Path:
    """Write ``dataset`` as a ``mrfetch-dataset/1`` folder (created if needed)
    and return its path.  ``compress``: True gzips every CSV, or a set of file
    names (``{"datapoints"}``) to gzip only those.  A stale sibling (``NAME.csv``
    when writing ``NAME.csv.gz`` and vice versa, or a calibration file when the
    dataset has none) is removed so the folder holds exactly this dataset.
    The content is not validated: use :func:`read_dataset` to check it."""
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
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "meta.json"
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(json.dumps(meta, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
    tmp.replace(path)  # as every file here: a reader never sees half of it
    tables = {"objects": dataset.objects, "datapoints": dataset.datapoints, "calibration": dataset.calibration}
    for name, table in tables.items():
        plain, gz = folder / f"{name}.csv", folder / f"{name}.csv.gz"
        target, stale = (gz, plain) if name in packed else (plain, gz)
        if stale.exists():
            stale.unlink()
        if table is None:
            if target.exists():
                target.unlink()
            continue
        _write_csv(table, name, target)
    return folder
