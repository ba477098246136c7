"""``mrfetch import-xdf FILE.xdf OUT [--participant P]``: an XDF recording of a
person's ``mrfetch-live/1`` streams (LabRecorder's) as a ``mrfetch-dataset/1``
folder, clocks synchronised by pyxdf (docs/live.md).  Bad input exits 2 naming
the file and what is wrong."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fusion.data.writer import write_dataset
from fusion.data.xdf import XDFError, import_xdf


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE.xdf", type=Path, help="the XDF file")
    parser.add_argument("out", metavar="OUT", type=Path, help="the dataset folder to write (new, empty or a dataset)")
    parser.add_argument("--participant", metavar="P", help="the participant to import (needed when the file holds "
                                                          "several)")


def _error(msg: str) -> int:
    print(f"mrfetch import-xdf: error: {msg}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    try:
        result = import_xdf(args.file, args.participant)
    except ModuleNotFoundError as exc:
        return _error(f"needs {exc.name}: pip install 'mrfetch[live]'")
    except (XDFError, ValueError) as exc:
        return _error(str(exc))
    try:
        write_dataset(result.dataset, args.out)
    except (OSError, ValueError) as exc:
        return _error(f"{args.out}: {exc}")
    for m in result.malformed:
        print(f"  skipped a malformed session sample: {m}", file=sys.stderr)
    if result.left_out:
        print(f"  left out requests without a target: {result.left_out}", file=sys.stderr)
    print(f"wrote {args.out}: participant {result.participant_id}, {result.requests} requests, "
          f"{len(result.dataset.datapoints)} rows")
    return 0
