"""The mrfetch cache (``$MRFETCH_CACHE`` or ``~/.cache/mrfetch``): one rule for every
disk cache of the program (the default data, fitted models, pick costs, cost policies).

- **Keys.** An entry is named by :func:`key` over everything its content depends on:
  the settings, the input files (:func:`dataset_files`) and the source of the code that
  computed it (:func:`source_hash`).  A change to any of them is another name, so a
  stale entry is never read.
- **Writes** are atomic (fusion.data.atomic: written beside, then renamed): a reader
  finds a whole entry or none.  Two processes writing one entry write the same bytes.
- **Reads** of a damaged entry warn and return None: the caller computes it again and
  overwrites it.
- **Locks** (:func:`locked`) only where computing an entry twice would be expensive
  (the default data).
"""
from __future__ import annotations

import fcntl
import hashlib
import json
import os
import pickle
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from fusion.data import atomic


def cache_dir() -> Path:
    env = os.environ.get("MRFETCH_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "mrfetch"


def source_hash(*packages, skip: tuple[str, ...] = ()) -> str:
    """A fingerprint of the Python sources of ``packages`` (imported package
    modules): what a cached result computed by that code is keyed on.  ``skip``:
    subfolders (relative to a package) whose code the result does not depend on."""
    h = hashlib.sha256()
    for package in packages:
        root = Path(package.__file__).parent
        for f in sorted(root.rglob("*.py")):
            if f.relative_to(root).parts[0] in skip:
                continue
            h.update(f"{package.__name__}/{f.relative_to(root)}".encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def key(**parts) -> str:
    """16 hex digits naming an entry by ``parts`` (JSON-able values; others by str)."""
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


def dataset_files(dataset) -> dict | None:
    """The identity of a dataset read from a folder: the folder and its files (name,
    size, mtime); None for an in-memory dataset (nothing to key on: not cached)."""
    folder = Path(dataset.source) if dataset.source else None
    if folder is None or not folder.is_dir():
        return None
    return {"folder": str(folder.resolve()),
            "files": [(f.name, f.stat().st_size, f.stat().st_mtime_ns) for f in sorted(folder.iterdir())
                      if f.is_file()]}


def dataset_key(dataset, *packages, **settings) -> str | None:
    """:func:`key` of something computed from ``dataset`` (its files) with ``settings`` by
    the code of ``packages``; None for an in-memory dataset (not cached)."""
    files = dataset_files(dataset)
    return None if files is None else key(**files, **settings, code=source_hash(*packages))


def entry(folder: str, name: str) -> Path:
    """The path of entry ``name`` in the cache's ``folder``."""
    return cache_dir() / folder / name


def read_pickle(path: Path | None):
    """The object stored at ``path``; None when there is none or it is damaged (warned)."""
    if path is None or not path.is_file():
        return None
    try:
        with path.open("rb") as fh:
            return pickle.load(fh)
    except Exception as exc:  # a damaged or incompatible file: computed again (and overwritten)
        warnings.warn(f"ignoring the cached entry {path} ({exc}); computing it again", UserWarning, stacklevel=3)
        return None


def write_pickle(path: Path | None, obj) -> None:
    if path is None:
        return
    atomic.remove_temporaries(path)  # what a writer killed mid-write left
    atomic.write_bytes(path, pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL))


def read_json(path: Path | None):
    """The JSON stored at ``path``; None when there is none or it is damaged."""
    if path is None or not path.is_file():
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):  # damaged: computed again (and overwritten)
        return None


def write_json(path: Path | None, value) -> None:
    if path is None:
        return
    atomic.write_text(path, json.dumps(value, sort_keys=True))


@contextmanager
def locked(path: Path) -> Iterator[None]:
    """Holds an exclusive ``flock`` on ``path`` (created if needed; never removed,
    since removing a lock file that another process waits on splits the lock).
    The kernel releases it when the holder exits, however it exits."""
    with open(path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
