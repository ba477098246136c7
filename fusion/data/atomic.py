"""All-or-nothing writes of files and folders that another run may read.

A file is written under a temporary name beside its final name and renamed over
it with :func:`os.replace`; a folder is built as a temporary sibling and renamed
into place.  A rename within one file system is atomic, so a reader (another
process, or the next run after this one was killed) sees the old content or the
whole new one, never half of it.  This guards against the writer being
interrupted or killed (``kill -9`` included), not against a power loss: nothing
is fsynced (docs/reliability.md).

Temporary names are hidden and carry the writer's pid, ``.NAME.PID-TOKEN.tmp``
plus NAME's suffix (OpenCV, numpy and matplotlib choose the format by it), so
what a killed writer left is recognised and removed by :func:`remove_temporaries`.
"""
from __future__ import annotations

import errno
import os
import re
import secrets
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

_TEMPORARY = re.compile(r"\.(?P<name>.+)\.(?P<pid>[0-9]+)-[0-9a-f]+\.tmp(?:\.[^.]*)?")


def temporary_sibling(path) -> Path:
    """A fresh hidden name beside ``path`` for this process, ending in ``path``'s suffix."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp{path.suffix}")


def parse_temporary(entry: str) -> tuple[str, int] | None:
    """``(NAME, PID)`` when ``entry`` (a file or folder name) is a temporary of NAME
    made by process PID (see :func:`temporary_sibling`), else None.  A temporary of
    a temporary (a dataset written into a folder that is itself being built) is
    one of the same NAME."""
    m = _TEMPORARY.fullmatch(entry)
    if not m:
        return None
    inner = parse_temporary(m["name"])
    return (inner[0] if inner else m["name"]), int(m["pid"])


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` runs on this machine (one of another user counts)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def remove_temporaries(path, *, all_owners: bool = False) -> list[Path]:
    """Removes the temporaries of ``path`` (files or folders beside it, see
    :func:`temporary_sibling`) whose writer is no longer running, or every one
    with ``all_owners`` (for a caller holding the lock that every writer of
    ``path`` takes).  Returns what was removed."""
    path = Path(path)
    try:
        entries = list(path.parent.iterdir())
    except FileNotFoundError:
        return []
    gone = []
    for entry in entries:
        found = parse_temporary(entry.name)
        if found is not None and found[0] == path.name and (all_owners or not pid_alive(found[1])):
            _remove(entry)
            gone.append(entry)
    return gone


@contextmanager
def replacing(path) -> Iterator[Path]:
    """``with replacing(path) as tmp:`` write the whole file to ``tmp``; on a normal
    exit it replaces ``path`` in one rename, on an exception it is removed and
    ``path`` is left as it was.  The parent folder is created if needed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_sibling(path)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_bytes(path, data: bytes) -> Path:
    """Writes ``data`` to ``path`` atomically (see :func:`replacing`); returns the path."""
    with replacing(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path, text: str, encoding: str = "utf-8") -> Path:
    """Writes ``text`` to ``path`` atomically (see :func:`replacing`); returns the path."""
    return write_bytes(path, text.encode(encoding))


@contextmanager
def replacing_folder(path) -> Iterator[Path]:
    """``with replacing_folder(path) as tmp:`` fill the new, empty folder ``tmp``; on
    a normal exit it is renamed to ``path``, on an exception removed.  An existing
    ``path`` is replaced whole: it is first renamed aside (so for a moment ``path``
    does not exist, and a writer killed right then leaves it absent), then removed.
    Whatever happens, ``path`` is absent, the old folder or the complete new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_sibling(path)
    tmp.mkdir()
    try:
        yield tmp
        _rename_into_place(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _rename_into_place(tmp: Path, path: Path) -> None:
    aside = []
    try:
        for _ in range(100):  # each retry means another writer put its folder there meanwhile
            try:
                os.rename(tmp, path)  # also replaces an empty folder
                return
            except OSError as exc:
                if exc.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                    raise
            old = temporary_sibling(path)
            try:
                os.rename(path, old)
            except FileNotFoundError:
                continue
            aside.append(old)
        raise OSError(f"could not rename {tmp} to {path}: other writers keep replacing it")
    finally:
        for old in aside:
            shutil.rmtree(old, ignore_errors=True)
