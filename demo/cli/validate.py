"""``mrfetch validate DIR``: check a dataset folder against ``mrfetch-dataset/1``.

Exit 0 and a summary when the dataset is valid; exit 2 and one
``FILE:LINE: COLUMN: message`` line per problem (on stderr) when it is not.
"""
from __future__ import annotations

import json
import sys

from fusion.data.describe import format_summary, summarise
from fusion.data.reader import inspect_dataset


def add_arguments(parser) -> None:
    parser.add_argument("folder", metavar="DIR", help="dataset folder (meta.json, objects.csv, datapoints.csv, ...)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args) -> int:
    dataset, problems = inspect_dataset(args.folder)
    if dataset is None:
        for line in problems:
            print(line, file=sys.stderr)
        print(f"{args.folder}: not a valid mrfetch-dataset/1 dataset", file=sys.stderr)
        return 2
    s = summarise(dataset)
    print(json.dumps(s, indent=2) if args.json else f"{args.folder}: valid mrfetch-dataset/1\n" + format_summary(s))
    return 0
