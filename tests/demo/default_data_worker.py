"""One process asking for the default dataset, for tests/demo/test_races.py.

Runs the real ``demo.default_data.default_dataset`` (cache check, lock, cleanup,
temporary folder, rename) with the generator shrunk to 2 participants x 2
requests, so that a run takes seconds; prints the folder it returns.

    python tests/demo/default_data_worker.py --log FILE [--hold S] [--pause-after-check DIR]

``--log``: appends ``generating PID`` before and ``generated PID`` after each
generation.  ``--hold S``: the generator then sleeps S seconds (its data written,
not yet marked or renamed; the lock held), a window in which to kill it.
``--hold-writing S``: it sleeps S seconds after writing the first CSV file instead
(logging ``writing PID``), the dataset's own temporary folder half full.
``--pause-after-check DIR``: after the first completeness check that finds no
dataset, creates DIR/checked and waits for DIR/go (the check-then-act point).
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import demo.default_data as dd
import demo.participants.simulate as sim
import fusion.data.writer as writer


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--log", required=True, type=Path)
    ap.add_argument("--hold", type=float, default=0.0)
    ap.add_argument("--hold-writing", type=float, default=0.0)
    ap.add_argument("--pause-after-check", type=Path)
    ap.add_argument("--kind", default="event")
    args = ap.parse_args()
    real_simulate_to, real_is_complete = sim.simulate_to, dd.is_complete

    def log(what: str) -> None:
        with open(args.log, "a") as fh:  # one short write per line: lines of processes do not interleave
            fh.write(f"{what} {os.getpid()}\n")

    def small(folder, config, seed, **kw):
        log("generating")
        out = real_simulate_to(folder, config.with_(participants=2, requests=2), seed, **kw)
        log("generated")
        time.sleep(args.hold)
        return out

    paused = []

    def is_complete(folder):
        done = real_is_complete(folder)
        if not done and args.pause_after_check and not paused:
            paused.append(True)
            (args.pause_after_check / "checked").touch()
            while not (args.pause_after_check / "go").exists():
                time.sleep(0.01)
        return done

    sim.simulate_to = small
    if args.hold_writing:
        real_write_csv = writer._write_csv

        def slow_write_csv(table, name, path):
            real_write_csv(table, name, path)
            log("writing")
            time.sleep(args.hold_writing)

        writer._write_csv = slow_write_csv
    dd.is_complete = is_complete
    print(dd.default_dataset(args.kind))


if __name__ == "__main__":
    main()
