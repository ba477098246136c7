"""Reader of ``mrfetch-dataset/1`` folders (docs/dataset.md): :func:`read_dataset`,
:func:`inspect_dataset`, and the rules of one row and one field (:func:`parse_row`,
:func:`parse_cell`, which live rows use too).

A CSV file is read by the fast path (:mod:`fusion.data.columnar`) unless it declines
the file; then by the careful parser here: the :mod:`csv` module in chunks, a column
converted whole by numpy where its values are plain, cell by cell (parse_cell) where
not, so that every problem is reported as ``FILE:LINE: COLUMN: message``.  Both, and
Parquet, check columns by :mod:`fusion.data.columns`; the cross-row checks are
:mod:`fusion.data.validate`'s.
"""
from __future__ import annotations

import csv
import gc
import gzip
import io
import json
import re
import zlib
from itertools import chain, islice
from pathlib import Path

import numpy as np

from fusion.data import schema
from fusion.data.columnar import converted, parse_fast, texts_column
# parse_row and RowError are this module's public API too (live rows check with them)
from fusion.data.columns import RowError, parse_row  # noqa: F401
from fusion.data.columns import header_columns, missing_column, parse_cell, report_refused, show
from fusion.data.dataset import Dataset, Table
from fusion.data.parquet import PARQUET_FILES, read_parquet
from fusion.data.parquet import SUFFIX as PARQUET_SUFFIX
from fusion.data.parsed import ParsedTable, Problems
from fusion.data.schema import COLUMNS, MISSING_BOOL, SCHEMA, DatasetError
from fusion.data.validate import check_tables

CHUNK_ROWS = 65536  # rows parsed at a time: bounds memory, keeps conversions large

# Characters of plain decimal numbers; a float column made of only these is converted whole.
_FLOAT_DELETE = b"0123456789+-.eE,"
_UNQUOTED = re.compile(r"[^,\r\n]*")
_ALL_COLUMNS = frozenset(col for decl in COLUMNS.values() for col, _, _ in decl)


def _locate(folder: Path, name: str, required: bool, problems: Problems) -> Path | None:
    plain, packed = folder / f"{name}.csv", folder / f"{name}.csv.gz"
    forms = [plain, packed] + ([folder / f"{name}{PARQUET_SUFFIX}"] if name in PARQUET_FILES else [])
    found = [p for p in forms if p.exists()]
    if len(found) > 1:
        names = [p.name for p in found]
        listed = " and ".join(names) if len(names) == 2 else f"{', '.join(names[:-1])} and {names[-1]}"
        problems.add(found[0].name, 0, "-", f"{'both ' if len(names) == 2 else ''}{listed} are present; keep only one")
        return None
    if not found:
        if required:
            expected = " or ".join(p.name for p in forms) if len(forms) == 2 else \
                f"{', '.join(p.name for p in forms[:-1])} or {forms[-1].name}"
            problems.add(plain.name, 0, "-", f"required file missing (expected {expected})")
        return None
    return found[0]


def _read_text(path: Path, problems: Problems) -> str | None:
    file = path.name
    if not path.is_file():
        problems.add(file, 0, "-", "not a regular file")
        return None
    try:
        data = path.read_bytes()
    except OSError as e:
        problems.add(file, 0, "-", f"cannot read: {e.strerror or e}")
        return None
    if file.endswith(".gz"):
        try:
            data = gzip.decompress(data)
        except (OSError, EOFError, zlib.error) as e:  # BadGzipFile is an OSError
            problems.add(file, 0, "-", f"not a valid gzip file ({e or type(e).__name__})")
            return None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        problems.add(file, line, "-", f"not valid UTF-8 (byte offset {e.start}: {e.reason})")
        return None
    return text[1:] if text.startswith("\ufeff") else text  # tolerate a UTF-8 byte-order mark


def _line_start(text: str, line: int) -> int:
    """Offset in ``text`` where physical ``line`` (1-based; CR, LF or CRLF breaks) starts."""
    if line <= 1:
        return 0
    for k, m in enumerate(re.finditer(r"\r\n|\r|\n", text), 2):
        if k == line:
            return m.end()
    return len(text)


def _long_field(text: str, limit: int) -> tuple[int, int | None]:
    """Where the csv module's field limit was hit: the physical line the row starts on
    and the 0-based index of the first field longer than ``limit`` (None if not found).
    Only run after that error, so it may be slow."""
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    start = 1
    try:
        for _ in reader:
            start = reader.line_num + 1
    except csv.Error:
        pass
    pos, n, j = _line_start(text, start), len(text), 0
    while pos < n:
        if text[pos] == '"':  # quoted: runs to the next quote not doubled
            end, length = pos + 1, 0
            while True:
                q = text.find('"', end)
                if q < 0:
                    length, end = length + n - end, n
                    break
                length += q - end
                if text.startswith('""', q):
                    length, end = length + 1, q + 2
                    continue
                end = q + 1
                break
        else:
            end = _UNQUOTED.match(text, pos).end()
            length = end - pos
        if length > limit:
            return start, j
        if end < n and text[end] == ",":
            pos, j = end + 1, j + 1
        else:
            break
    return start, None


def _csv_error(file: str, text: str, header: list[str] | None, line: int, err: csv.Error,
               problems: Problems) -> None:
    limit = csv.field_size_limit()
    if "field larger than field limit" not in str(err):
        problems.add(file, line, "-", f"malformed CSV: {err}")
        return
    start, j = _long_field(text, limit)
    col = header[j] if header is not None and j is not None and j < len(header) else "-"
    where = f"field {j + 1}" if j is not None else "a field"
    problems.add(file, start, col if col in _ALL_COLUMNS else "-",
                 f"{where} is longer than {limit} characters, the most a CSV field may hold here "
                 "(a damaged file? a quote that never closes?)")


def _nul_fields(flat: list, header: list[str], wanted: set[str], starts: np.ndarray, file: str,
                problems: Problems) -> dict[str, np.ndarray]:
    """Reports every field holding a NUL byte (text never does: a damaged or binary
    file) and blanks it in ``flat`` to a harmless placeholder, so it is reported once.
    Returns, per schema column, the mask of rows whose value was such a field."""
    nfields, masks = len(header), {}
    for j, name in enumerate(header):
        hits = [i for i, v in enumerate(flat[j::nfields]) if "\x00" in v]
        if not hits:
            continue
        col = name if name in wanted else "-"
        for i in hits:
            problems.add(file, starts[i], col, f"a NUL byte in field {j + 1} ({show(flat[i * nfields + j])}); "
                                               "a CSV file holds text: is it damaged or binary?")
            flat[i * nfields + j] = "0"  # converts as every kind; the mask keeps it out of the checks
        if col != "-":
            masks[col] = np.zeros(len(starts), bool)
            masks[col][hits] = True
    return masks


def _line_breaks(value: str) -> int:
    # Physical line breaks inside a (quoted) field, as io's universal newlines count them.
    return value.count("\n") + value.count("\r") - value.count("\r\n")


def parse_csv(path: Path, name: str, problems: Problems, fast: bool = True) -> ParsedTable | None:
    """Parse one CSV file of the schema ``name``; None if it could not be parsed
    at all (problems say why).  A plainly valid file is parsed by the columnar fast
    path (:mod:`fusion.data.columnar`); any other by the careful parser below,
    which names every problem's line and column."""
    if fast:
        table = parse_fast(path, name)
        if table is not None:
            return table
    # The millions of row lists csv.reader makes trigger cyclic-GC passes that
    # cost about a third of the parse; none of them can form a cycle.
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        return _parse_csv(path, name, problems)
    finally:
        if was_enabled:
            gc.enable()


def _parse_csv(path: Path, name: str, problems: Problems) -> ParsedTable | None:
    text = _read_text(path, problems)
    if text is None:
        return None
    file = path.name
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    try:
        header = next(reader)
    except StopIteration:
        problems.add(file, 1, "-", "empty file (no header row)")
        return None
    except csv.Error as e:
        _csv_error(file, text, None, max(reader.line_num, 1), e, problems)
        return None
    if not header:
        problems.add(file, 1, "-", "empty header row")
        return None
    has_nul = "\x00" in text  # rare: then every field is searched for it
    if has_nul:
        for j, field in enumerate(header):
            if "\x00" in field:
                problems.add(file, 1, "-", f"a NUL byte in header field {j + 1} ({show(field)}); a CSV file "
                                           "holds text: is it damaged or binary?")
    decl = {col: kind for col, kind, _ in COLUMNS[name]}
    position, twice, missing = header_columns(header, name)
    for col, first, j in twice:
        problems.add(file, 1, col, f"column appears twice in the header (fields {first + 1} and {j + 1})")
    for col in missing:
        problems.add(file, 1, col, "required column missing from the header")
    wanted = [(col, position[col], kind) for col, kind in decl.items() if col in position]
    nfields = len(header)

    interned: dict[str, str] = {}  # one str object per distinct text of the file
    chunks: dict[str, list[np.ndarray]] = {col: [] for col, _, _ in wanted}
    bad_chunks: dict[str, list[np.ndarray]] = {col: [] for col, _, _ in wanted}
    line_chunks: list[np.ndarray] = []
    prev_line = reader.line_num
    while True:
        try:
            rows = list(islice(reader, CHUNK_ROWS))
        except csv.Error as e:
            # The rest of the file cannot be trusted: report, and skip the cross-row checks.
            _csv_error(file, text, header, reader.line_num, e, problems)
            return None
        if not rows:
            break
        cur_line = reader.line_num
        if cur_line - prev_line == len(rows):
            starts = np.arange(prev_line + 1, cur_line + 1, dtype=np.int64)
        else:  # some quoted field spans lines: count its line breaks
            span = np.fromiter((1 + sum(map(_line_breaks, r)) for r in rows), np.int64, len(rows))
            starts = prev_line + 1 + np.concatenate(([0], np.cumsum(span)[:-1]))
        prev_line = cur_line
        lens = np.fromiter(map(len, rows), np.int64, len(rows))
        ragged = lens != nfields
        if ragged.any():
            for i in np.flatnonzero(ragged).tolist():
                if lens[i] == 0:
                    problems.add(file, starts[i], "-", "blank line (every row needs all fields)")
                else:
                    problems.add(file, starts[i], "-",
                                 f"row has {lens[i]} fields, the header has {nfields}")
            keep = np.flatnonzero(~ragged).tolist()
            rows = [rows[i] for i in keep]
            starts = starts[~ragged]
            if not rows:
                continue
        flat = list(chain.from_iterable(rows))  # then a column is a strided slice: cheaper than zip(*rows)
        del rows
        line_chunks.append(starts)
        nul = _nul_fields(flat, header, set(decl), starts, file, problems) if has_nul else {}
        for col, j, kind in wanted:
            arr, bad = _convert(flat[j::nfields], kind, name, col, starts, file, problems, interned)
            if col in nul:
                bad |= nul[col]
            chunks[col].append(arr)
            bad_chunks[col].append(bad)

    lines = np.concatenate(line_chunks) if line_chunks else np.zeros(0, np.int64)
    n = len(lines)
    columns: dict[str, np.ndarray] = {}
    bad: dict[str, np.ndarray] = {}
    for col, kind in decl.items():
        if col in chunks and chunks[col]:
            columns[col] = np.concatenate(chunks[col])
            b = np.concatenate(bad_chunks[col])
            if b.any():
                bad[col] = b
        else:
            columns[col] = missing_column(kind, n)
    return ParsedTable(file, name, columns, lines, set(position), bad)


def _plain_numbers(values: list, allowed: bytes) -> bool:
    """All values use only ``allowed`` ASCII characters (so pyarrow and float() accept
    exactly the plain decimal syntax: no spaces, underscores, 'inf' or non-ASCII digits)."""
    try:
        joined = ",".join(values).encode("ascii")
    except UnicodeEncodeError:
        return False
    return not joined.translate(None, allowed)


def _parse_each(arr: np.ndarray, kind: str, values: list, bad: np.ndarray, lines: np.ndarray, file: str, col: str,
                problems: Problems) -> np.ndarray:
    """The slow path of a column: every cell by the careful rule (parse_cell), each
    problem reported with its line; ``arr`` holds the fill value of a bad cell."""
    for i, v in enumerate(values):
        try:
            arr[i] = parse_cell(kind, v)
        except ValueError as e:
            problems.add(file, lines[i], col, str(e))
            bad[i] = True
    return arr


def _convert(values: list, kind: str, name: str, col: str, lines: np.ndarray, file: str,
             problems: Problems, interned: dict) -> tuple[np.ndarray, np.ndarray]:
    """Column strings -> numpy array of the kind, plus a mask of bad values: the fast
    path's conversion (:func:`~fusion.data.columnar.converted`) where it takes every
    value, else every cell by parse_cell, each problem named with its line."""
    n = len(values)
    bad = np.zeros(n, bool)
    try:
        if kind == "float" and not _plain_numbers(values, _FLOAT_DELETE):
            raise ValueError("not plain numbers")  # 'inf', spaces, ...: parse_cell decides
        arr, empty, _ = converted(texts_column(values, kind), kind, interned)
    except ValueError:
        arr = _parse_each(missing_column(kind, n), kind, values, bad, lines, file, col, problems)
        if kind == "float":  # an empty field is NaN, and so is the text "nan"
            empty = np.isnan(arr)
            empty[empty] = [values[i] == "" for i in np.flatnonzero(empty).tolist()]
        elif kind == "int":
            empty = np.zeros(n, bool)  # an empty int is a bad value already
        else:
            empty = arr == ("" if kind == "str" else MISSING_BOOL)
    return arr, report_refused(arr, kind, name, col, empty, bad, lambda i: show(values[i]), file, lines, problems)


def read_meta(folder: Path, problems: Problems) -> dict | None:
    path = folder / "meta.json"
    file = path.name
    if not path.exists():
        problems.add(file, 0, "-", "required file missing")
        return None
    text = _read_text(path, problems)  # regular file, readable, UTF-8, one BOM tolerated
    if text is None:
        return None
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as e:
        problems.add(file, e.lineno, "-", f"not valid JSON: {e.msg} (column {e.colno})")
        return None
    except RecursionError:
        problems.add(file, 1, "-", "not valid JSON: nested too deeply")
        return None
    if not isinstance(meta, dict):
        problems.add(file, 1, "-", f"must hold a JSON object, found {type(meta).__name__}")
        return None

    def key_line(key: str) -> int:
        at = text.find(f'"{key}"')
        return text.count("\n", 0, at) + 1 if at >= 0 else 1

    ok = True
    if "schema" not in meta:
        problems.add(file, 1, "schema", f"required key missing (expected {SCHEMA!r})")
        ok = False
    elif meta["schema"] != SCHEMA:
        problems.add(file, key_line("schema"), "schema",
                     f"unknown schema {meta['schema']!r}; this reader reads {SCHEMA!r} only")
        ok = False
    if "sampling" in meta:
        s = meta["sampling"]
        good = s == "event" or (isinstance(s, (int, float)) and not isinstance(s, bool)
                                and np.isfinite(s) and s > 0)
        if not good:
            problems.add(file, key_line("sampling"), "sampling",
                         f"must be \"event\" or a positive number of Hz, found {json.dumps(s)[:40]}")
            ok = False
    return meta if ok else None


def inspect_dataset(folder, *, fast: bool = True) -> tuple[Dataset | None, list[str]]:
    """Read and check a dataset folder: ``(dataset, [])`` when it is valid,
    ``(None, problems)`` otherwise.  Never raises for bad input.  ``fast=False``
    reads every CSV file with the careful parser (the same result, slower)."""
    folder = Path(folder)
    problems = Problems()
    if not folder.is_dir():
        why = "is a file, not a directory" if folder.exists() else "no such directory"
        problems.add(str(folder), 0, "-", f"not a dataset folder ({why})")
        return None, problems.lines()
    meta = read_meta(folder, problems)
    parsed: dict[str, ParsedTable | None] = {}
    for name in schema.FILES:
        path = _locate(folder, name, name in schema.REQUIRED_FILES, problems)
        if path is None:
            parsed[name] = None
        elif path.suffix == PARQUET_SUFFIX:
            parsed[name] = read_parquet(path, name, problems)
        else:
            parsed[name] = parse_csv(path, name, problems, fast)
    check_tables(parsed, problems)
    if problems or meta is None or parsed["objects"] is None or parsed["datapoints"] is None:
        if not problems:  # pragma: no cover - every None above comes with a problem
            problems.add(str(folder), 0, "-", "invalid dataset")
        return None, problems.lines()
    cal = parsed["calibration"]
    dataset = Dataset(
        meta=meta,
        objects=Table(parsed["objects"].columns),
        datapoints=Table(parsed["datapoints"].columns),
        calibration=Table(cal.columns) if cal is not None else None,
        source=str(folder),
    )
    return dataset, []


def read_dataset(folder, *, fast: bool = True) -> Dataset:
    """Read a ``mrfetch-dataset/1`` folder.  Raises DatasetError listing every
    problem (``FILE:LINE: COLUMN: message``) if it does not follow the format."""
    dataset, problems = inspect_dataset(folder, fast=fast)
    if dataset is None:
        raise DatasetError(problems)
    return dataset
