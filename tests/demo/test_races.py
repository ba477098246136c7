"""Races and interrupted work, with real processes (docs/reliability.md).

Several processes generating the default data at once, one killed (``kill -9``)
at a random moment or while it holds the lock mid-generation; a forced
interleaving at the check-then-act point of the cache; ``mrfetch simulate OUT``
killed while it writes.  The processes run the real code paths; only the
generator is shrunk (tests/demo/default_data_worker.py).  A damaged model-cache
file of the demo is rebuilt with a warning.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from demo.loop.fitting import fit_filter
from demo.participants.simulate import read_truth, simulate
from demo.participants.simulation_config import SimulationConfig
from fusion.data.atomic import parse_temporary
from fusion.data.reader import read_dataset
from fusion.data.writer import write_dataset

ROOT = Path(__file__).resolve().parents[2]
WORKER = ROOT / "tests" / "demo" / "default_data_worker.py"
SMALL = dict(participants=2, requests=2)  # the worker's generator
WAIT_S = 120


def _env(cache: Path) -> dict:
    env = dict(os.environ, MRFETCH_CACHE=str(cache), PYTHONPATH=str(ROOT))
    return env


def _worker(cache: Path, log: Path, *extra) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(WORKER), "--log", str(log), *map(str, extra)], cwd=ROOT,
                            env=_env(cache), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _reap(victim: subprocess.Popen) -> None:
    """A killed worker's exit.  Its pipes are not read to their end: the joblib workers
    it generated with outlive it (idle, holding no lock) and keep them open."""
    victim.wait(timeout=WAIT_S)
    victim.stdout.close()
    victim.stderr.close()


def _finish(proc: subprocess.Popen) -> tuple[int, str]:
    out, err = proc.communicate(timeout=WAIT_S)
    assert proc.returncode in (0, -signal.SIGKILL), err
    return proc.returncode, out.strip()


def _wait_for(predicate, what: str, timeout: float = WAIT_S) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.01)


def _log(log: Path) -> list[tuple[str, int]]:
    if not log.exists():
        return []
    return [(w, int(p)) for w, p in (line.split() for line in log.read_text().splitlines())]


def _owner(entry: Path, name: str | None = None) -> int | None:
    """The pid whose temporary ``entry`` (of ``name``, if given) is, else None."""
    found = parse_temporary(entry.name)
    return found[1] if found and name in (None, found[0]) else None


def _expected_small_dataset():
    ds, _ = simulate(SimulationConfig(**SMALL), seed=0)
    return ds


def _assert_cache_holds_one_complete_dataset(cache: Path, folder: Path) -> None:
    assert folder.parent == cache and (folder / ".complete").is_file()
    assert read_dataset(folder).equals(_expected_small_dataset())
    assert read_truth(folder)["seed"] == 0
    # no temporaries left: the dataset and the lock files only
    assert sorted(p.name for p in cache.iterdir() if not p.name.endswith(".lock")) == [folder.name]


def test_processes_generating_at_once_one_killed_at_a_random_moment(tmp_path, rng):
    cache, log = tmp_path / "cache", tmp_path / "log"
    # the victim holds the lock for a while if it gets it first; the others just wait
    victim = _worker(cache, log, "--hold", 0.5)
    others = [_worker(cache, log) for _ in range(3)]
    time.sleep(rng.uniform(0.3, 2.5))  # seeded: MRFETCH_TEST_SEED replays it
    victim.send_signal(signal.SIGKILL)
    _reap(victim)
    results = [_finish(p) for p in others]
    assert [rc for rc, _ in results] == [0, 0, 0]
    folders = {out for _, out in results}
    assert len(folders) == 1
    folder = Path(folders.pop())
    _assert_cache_holds_one_complete_dataset(cache, folder)
    # the lock makes the others wait instead of generating: one generation at most besides the victim's
    by_others = [p for w, p in _log(log) if w == "generating" and p != victim.pid]
    assert len(by_others) <= 1, _log(log)
    # the next run re-uses it
    rc, out = _finish(_worker(cache, log))
    assert (rc, out) == (0, str(folder))
    assert len([p for w, p in _log(log) if w == "generating" and p != victim.pid]) == len(by_others)


@pytest.mark.parametrize("when", ["generated", "writing"])
def test_generator_killed_while_holding_the_lock_is_cleaned_up(tmp_path, when):
    """Killed with its data written but not renamed, or halfway through writing it
    (then a temporary of the dataset sits inside the cache's temporary folder's place)."""
    cache, log = tmp_path / "cache", tmp_path / "log"
    victim = _worker(cache, log, "--hold" if when == "generated" else "--hold-writing", 60)
    _wait_for(lambda: (when, victim.pid) in _log(log), f"the victim to be {when}")
    victim.send_signal(signal.SIGKILL)
    _reap(victim)
    left = [p for p in cache.iterdir() if _owner(p) == victim.pid]
    assert left and any(list(p.rglob("*.csv")) for p in left)  # its data, never renamed into place
    assert not any(p.name.startswith("sim-") for p in cache.iterdir())
    results = [_finish(p) for p in [_worker(cache, log) for _ in range(2)]]
    assert [rc for rc, _ in results] == [0, 0] and results[0][1] == results[1][1]
    _assert_cache_holds_one_complete_dataset(cache, Path(results[0][1]))
    assert not any(p.exists() for p in left)
    assert len([p for w, p in _log(log) if w == "generating" and p != victim.pid]) == 1


def test_check_then_act_a_complete_dataset_is_never_removed(tmp_path):
    """A checks the cache (empty) and pauses; B generates the dataset; A goes on.
    A must take B's dataset as it is, not remove it and generate its own."""
    cache, log, gate = tmp_path / "cache", tmp_path / "log", tmp_path / "gate"
    gate.mkdir()
    a = _worker(cache, log, "--pause-after-check", gate)
    _wait_for(lambda: (gate / "checked").exists(), "A to pass its first check")
    rc, out = _finish(_worker(cache, log))
    assert rc == 0
    folder = Path(out)
    inode = (folder.stat().st_ino, (folder / "datapoints.csv").stat().st_ino)
    with open(folder / "datapoints.csv", "rb") as in_use:  # B's dataset is being read
        (gate / "go").touch()
        rc_a, out_a = _finish(a)
        assert (rc_a, out_a) == (0, out)
        assert in_use.read(7) == b"partici"
    assert (folder.stat().st_ino, (folder / "datapoints.csv").stat().st_ino) == inode
    assert [w for w, p in _log(log) if w == "generating"] == ["generating"]  # B's only
    _assert_cache_holds_one_complete_dataset(cache, folder)


def _simulate_cmd(out: Path) -> list[str]:
    return [sys.executable, "-m", "demo.cli", "simulate", str(out), "--participants", "3", "--requests", "4",
            "--sampling", "120"]


def _has_meta(parent: Path) -> bool:
    return any((p / "meta.json").exists() for p in parent.iterdir())


def test_simulate_killed_while_writing_leaves_no_half_dataset(tmp_path, rng):
    parent = tmp_path / "data"
    parent.mkdir()
    out = parent / "ds"
    env = _env(tmp_path / "cache")
    proc = subprocess.Popen(_simulate_cmd(out), cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    _wait_for(lambda: _has_meta(parent) or proc.poll() is not None, "simulate to start writing", timeout=WAIT_S)
    time.sleep(rng.uniform(0.0, 0.1))  # writing the CSVs takes ~0.3-1 s here
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=WAIT_S)
    assert proc.returncode == -signal.SIGKILL, "simulate finished before it was killed: make the data larger"
    expected, _ = simulate(SimulationConfig(participants=3, requests=4, sampling=120), seed=0)
    if out.exists():  # killed after the rename
        assert read_dataset(out).equals(expected)
    leftovers = [p for p in parent.iterdir() if _owner(p, out.name) == proc.pid]
    # the next run works, and removes what the killed one left
    done = subprocess.run(_simulate_cmd(out), cwd=ROOT, env=env, capture_output=True, text=True, timeout=WAIT_S)
    assert done.returncode == 0, done.stderr
    assert read_dataset(out).equals(expected) and read_truth(out)["seed"] == 0
    assert [p.name for p in parent.iterdir()] == ["ds"]
    assert leftovers or out.exists()  # it was killed with its temporary folder there, or after the rename


def test_simulate_into_an_existing_folder(tmp_path, capsys):
    from demo.cli.main import main

    out = tmp_path / "ds"
    write_dataset(_expected_small_dataset(), out, compress=True)
    (out / "notes.txt").write_text("belongs to the old dataset")
    assert main(["simulate", str(out), "--participants", "2", "--requests", "3"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["calibration.csv", "datapoints.csv", "meta.json",
                                                     "objects.csv", "truth.json"]  # replaced whole
    assert len(read_dataset(out).requests) == 6
    other = tmp_path / "home"
    other.mkdir()
    (other / "thesis.tex").write_text("not a dataset")
    capsys.readouterr()
    assert main(["simulate", str(other), "--participants", "2", "--requests", "2"]) == 2
    err = capsys.readouterr().err
    assert "not a dataset folder" in err and "new or empty folder" in err
    assert [p.name for p in other.iterdir()] == ["thesis.tex"]


@pytest.mark.parametrize("damage", ["truncated", "garbage"])
def test_damaged_model_cache_file_is_rebuilt_with_a_warning(tmp_path, monkeypatch, damage):
    monkeypatch.setenv("MRFETCH_CACHE", str(tmp_path / "cache"))
    ds, _ = simulate(SimulationConfig(participants=3, requests=2), seed=1)
    dataset = read_dataset(write_dataset(ds, tmp_path / "ds"))
    pid = dataset.participants[0]
    fresh = fit_filter(dataset, pid, "bf", cache=True)
    [path] = (tmp_path / "cache" / "demo-models").iterdir()
    good = path.read_bytes()
    # seeded garbage: os.urandom made the unpickling error, and so the warning's text, vary by run
    garbage = np.random.default_rng(0).bytes(len(good))
    path.write_bytes(good[: len(good) // 2] if damage == "truncated" else garbage)
    with pytest.warns(UserWarning, match=r"ignoring the cached entry .*; computing it again"):
        rebuilt = fit_filter(dataset, pid, "bf", cache=True)
    assert path.read_bytes() == good  # rewritten whole
    np.testing.assert_array_equal(rebuilt.model.precision_["head"], fresh.model.precision_["head"])
    row = dataset.request_rows(0).row(2)
    np.testing.assert_array_equal(rebuilt.reset().step(row), fresh.reset().step(row))
    loaded = []
    fit_filter(dataset, pid, "bf", cache=True, progress=loaded.append)  # now loaded, no warning
    assert any("loaded from the cache" in s for s in loaded)
