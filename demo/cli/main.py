"""``mrfetch`` command line: one subcommand per capability.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and
``run(args) -> int``; modules are imported only when their command runs, so that
``mrfetch validate`` does not pay for PyBullet or OMPL.
"""
from __future__ import annotations

import argparse
import importlib
import sys

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "validate": ("demo.cli.validate", "check a dataset folder against mrfetch-dataset/1"),
    "simulate": ("demo.cli.simulate", "write a simulated dataset of participants"),
    "convert": ("demo.cli.convert", "the same dataset stored as Parquet or as CSV"),
    "calibrate": ("demo.cli.calibrate", "per-participant calibration error (leave-one-point-out)"),
    "evaluate": ("demo.cli.evaluate", "leave-one-participant-out evaluation (Tables 1 and 2)"),
    "patterns": ("demo.cli.patterns", "temporal patterns of the GMM priors and a request timeline"),
    "render": ("demo.cli.render", "render the mixed-reality preview of one request's first decision"),
    "demo": ("demo.cli.demo", "closed-loop demo: replay, commit, plan, preview, feedback"),
    "interact": ("demo.cli.interact", "the robot in the conversation: live people react to its previews"),
    "live": ("demo.cli.live", "the robot for a real person: LSL streams in, the robot's guesses out"),
    "stream": ("demo.cli.stream", "headset stand-in: publish a participant as LSL streams in real time"),
    "import-xdf": ("demo.cli.import_xdf", "convert an XDF recording of mrfetch-live/1 streams to a dataset"),
    "view": ("demo.cli.view", "a session in the browser: robot, rays and belief over time (the 'view' extra)"),
}
# an optional library -> the extra that installs it (a command that needs one says so)
EXTRAS = {"pylsl": "live", "pyxdf": "live", "viser": "view", "yourdfpy": "view"}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mrfetch", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        # Arguments are added lazily (see main) so building the parser stays cheap.
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0] in ("-h", "--help"):
        parser.print_help()
        return 0 if argv else 2
    name = argv[0]
    if name not in COMMANDS:
        parser.error(f"unknown command {name!r}; choose from {', '.join(COMMANDS)}")
    try:
        module = importlib.import_module(COMMANDS[name][0])
    except ModuleNotFoundError as exc:
        if exc.name not in EXTRAS:
            raise
        print(f"mrfetch {name}: error: needs {exc.name}: pip install 'mrfetch[{EXTRAS[exc.name]}]'", file=sys.stderr)
        return 2
    sub = argparse.ArgumentParser(prog=f"mrfetch {name}", description=COMMANDS[name][1])
    module.add_arguments(sub)
    args = sub.parse_args(argv[1:])
    return int(module.run(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
