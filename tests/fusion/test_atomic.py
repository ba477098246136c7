"""fusion.data.atomic: whole files and folders or nothing, and the cleanup of
what a killed writer left (a real process, killed with SIGKILL)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from fusion.data import atomic

ROOT = Path(__file__).resolve().parents[2]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "summary.json"
    path.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic.replacing(path) as tmp:
            tmp.write_text("half")
            assert path.read_text() == "old"  # not visible before the rename
            raise RuntimeError("interrupted")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]
    assert atomic.write_text(path, "new é") == path and path.read_text(encoding="utf-8") == "new é"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_temporaries_keep_the_suffix_and_are_recognised(tmp_path):
    tmp = atomic.temporary_sibling(tmp_path / "a_plan.npz")
    assert tmp.parent == tmp_path and tmp.suffix == ".npz" and tmp.name.startswith(".a_plan.npz.")
    assert atomic.parse_temporary(tmp.name) == ("a_plan.npz", os.getpid())
    folder = atomic.temporary_sibling(tmp_path / "sim-7.5hz-seed0")
    assert atomic.parse_temporary(folder.name) == ("sim-7.5hz-seed0", os.getpid())
    inner = atomic.temporary_sibling(folder)  # a dataset written into a folder being built
    assert atomic.parse_temporary(inner.name) == ("sim-7.5hz-seed0", os.getpid())
    for name in ("a_plan.npz", ".a_plan.npz", ".a.12.tmp", ".x.lock"):
        assert atomic.parse_temporary(name) is None


def test_a_folder_is_replaced_whole_or_not_at_all(tmp_path):
    final = tmp_path / "ds"
    with atomic.replacing_folder(final) as tmp:
        (tmp / "a").write_text("1")
        assert not final.exists()
    assert sorted(p.name for p in final.iterdir()) == ["a"]
    with pytest.raises(KeyboardInterrupt):
        with atomic.replacing_folder(final) as tmp:
            (tmp / "b").write_text("2")
            raise KeyboardInterrupt
    assert sorted(p.name for p in final.iterdir()) == ["a"]
    with atomic.replacing_folder(final) as tmp:
        (tmp / "b").write_text("2")
    assert sorted(p.name for p in final.iterdir()) == ["b"]
    assert [p.name for p in tmp_path.iterdir()] == ["ds"]  # nothing left aside


def test_only_the_temporaries_of_dead_writers_are_removed(tmp_path):
    # a real writer, killed with SIGKILL halfway through a file
    code = ("import sys, time; from fusion.data import atomic\n"
            "with atomic.replacing(sys.argv[1]) as tmp:\n"
            "    tmp.write_text('half'); print(tmp, flush=True); time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "out.json")], stdout=subprocess.PIPE,
                            text=True, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    left = proc.stdout.readline().strip()
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert os.path.exists(left) and not (tmp_path / "out.json").exists()
    mine = atomic.temporary_sibling(tmp_path / "out.json")
    mine.write_text("being written")
    other = atomic.temporary_sibling(tmp_path / "other.json")
    other.write_text("another file's")
    assert [p.name for p in atomic.remove_temporaries(tmp_path / "out.json")] == [os.path.basename(left)]
    assert mine.exists() and other.exists()  # a live writer's, and another name's
    assert atomic.remove_temporaries(tmp_path / "out.json", all_owners=True) == [mine]
    assert other.exists()
