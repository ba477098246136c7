"""Default data without a download: the default simulated dataset (default
parameters, seed 0), generated deterministically on first use into a cache
folder and re-used afterwards.

The cache is ``$MRFETCH_CACHE`` or ``~/.cache/mrfetch``.  Each dataset lives in
a folder named after its kind and a fingerprint of the simulator's defaults and
of its source (every module of ``demo/participants``), so a changed simulator,
its parameters or its behaviour, never re-uses a stale dataset.  It is written into a
temporary sibling folder and renamed into place only when complete, so an
interrupted run never leaves half a dataset behind.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import asdict
from pathlib import Path

COMPLETE_MARKER = ".complete"
SIMULATOR_SOURCE = Path(__file__).resolve().parent / "participants"
KINDS_HELP = "'event' or a sampling rate in Hz such as '60'"


def cache_dir() -> Path:
    env = os.environ.get("MRFETCH_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "mrfetch"


def _sampling(kind) -> str | int | float:
    from demo.participants.simulation_config import SAMPLING_EVENT

    if kind == SAMPLING_EVENT:
        return kind
    try:
        hz = float(str(kind).lower().removesuffix("hz"))
    except ValueError:
        raise ValueError(f"unknown default dataset kind {kind!r}; use {KINDS_HELP}") from None
    if not (hz > 0 and hz != float("inf")):
        raise ValueError(f"unknown default dataset kind {kind!r}; use {KINDS_HELP}")
    return int(hz) if hz.is_integer() else hz


def simulator_source_hash() -> str:
    """SHA-256 of the simulator's source: the modules of demo/participants, by name."""
    digest = hashlib.sha256()
    for path in sorted(SIMULATOR_SOURCE.glob("*.py")):
        digest.update(path.name.encode("utf-8") + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def fingerprint(config) -> str:
    """12 hex digits naming a simulator configuration and source."""
    text = json.dumps(asdict(config), sort_keys=True, default=str) + simulator_source_hash()
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:12]


def default_dataset(kind="event", *, seed: int = 0) -> Path:
    """Folder of the default simulated dataset (30 participants x 20 requests,
    seed 0), generating it on first use.  ``kind``: 'event' (the paper's event
    sampling) or a fixed rate in Hz."""
    from demo.participants.simulation_config import SimulationConfig
    from demo.participants.simulate import simulate_to

    sampling = _sampling(kind)
    config = SimulationConfig(sampling=sampling)
    name = f"sim-{sampling if sampling == 'event' else str(sampling) + 'hz'}-seed{seed}-{fingerprint(config)}"
    root = cache_dir()
    final = root / name
    if (final / COMPLETE_MARKER).is_file():
        return final
    root.mkdir(parents=True, exist_ok=True)
    if final.exists():  # present but incomplete (e.g. copied by hand): rebuild it
        shutil.rmtree(final)
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}.", dir=root))
    try:
        simulate_to(tmp, config, seed)
        (tmp / COMPLETE_MARKER).write_text("ok\n", encoding="utf-8")
        try:
            os.rename(tmp, final)
        except OSError:
            # another process finished first: keep its copy if complete
            if not (final / COMPLETE_MARKER).is_file():
                raise
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final
