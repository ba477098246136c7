"""``mrfetch view``: a session in the browser (docs/view.md).

Serves a local page (viser) for one request of a ``mrfetch demo`` folder, or of a
dataset folder (``--participant``, ``--request``; what ``mrfetch live --record``
writes): the table and blocks, the person's head and finger rays, fixations and
speech, the robot's belief (bars and a plot), the Panda with the planned path and the
motion, on a time slider with the attempts, answers and exclusions marked.
``--export DIR`` writes a static copy (DIR/index.html) instead of serving.

Binds 127.0.0.1 unless ``--host`` says otherwise (with a warning); the page is
viser's bundled client, and no file of the session is served.  Needs the ``view``
extra (``pip install ".[view]"``).
"""
from __future__ import annotations

import argparse
import errno
import ipaddress
import socket
import sys
import time
from pathlib import Path

from demo.cli.args import add_vocabulary_argument, port_arg, seed_arg, threshold_arg
from demo.view.sources import SourceError, dataset_timeline, demo_timeline, interact_session, interact_sessions
from fusion.config import MODELS

try:  # the 'view' extra (viser, yourdfpy): without it the command says what to install
    import viser

    from demo.view.export import export_html
    from demo.view.scene import ViewerPage
except ImportError as exc:
    VIEW_MISSING: str | None = str(exc)
else:
    VIEW_MISSING = None

DATASET_MODEL = "bf+tp+oa"
DEFAULT_PORT = 8080
DEFAULT_HOST = "127.0.0.1"
PROG = "mrfetch view"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("session", metavar="SESSION", type=Path,
                        help="a mrfetch demo folder (summary.json), a mrfetch interact --renders folder "
                             "(with --model and --participant), or a dataset folder (meta.json) with "
                             "--participant and --request")
    parser.add_argument("--participant", metavar="ID",
                        help="dataset or interact --renders folder: the participant (default: the first)")
    parser.add_argument("--request", metavar="R", type=seed_arg,
                        help="the request id (default: the session's or the participant's first)")
    parser.add_argument("--model", choices=MODELS, default=None,
                        help=f"dataset: the fusion model whose belief is shown (default {DATASET_MODEL}); interact "
                             "--renders folder: the model whose session is shown (default: the first recorded)")
    parser.add_argument("--seed", type=seed_arg, default=0, help="dataset: seed of the planner and the fit (0)")
    parser.add_argument("--threshold", type=threshold_arg, default=None,
                        help="dataset: voluntary decision threshold (default: the filter's, 0.85)")
    add_vocabulary_argument(parser)
    parser.add_argument("--port", type=port_arg, default=DEFAULT_PORT, help=f"port (default {DEFAULT_PORT})")
    parser.add_argument("--host", default=DEFAULT_HOST,
                        help=f"address to bind (default {DEFAULT_HOST}, this machine only; another address "
                             "shows the session to the network, with a warning)")
    parser.add_argument("--at", type=float, default=None, metavar="T",
                        help="request time shown first (default: the first guess, else the start)")
    parser.add_argument("--export", type=Path, default=None, metavar="DIR",
                        help="write a static copy (DIR/index.html, opens without Python) instead of serving")
    parser.add_argument("--fps", type=float, default=10.0, help="--export: frames per second of request time")


def _error(msg: str) -> int:
    print(f"{PROG}: error: {msg}", file=sys.stderr)
    return 2


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def port_problem(host: str, port: int) -> str | None:
    """Why ``host:port`` cannot be served (in use, an address not of this machine), or None."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                return f"port {port} on {host} is in use (choose another with --port)"
            return f"cannot listen on {host}:{port}: {exc.strerror or exc}"
    return None


def session_kind(folder: Path) -> str | None:
    """"demo" (summary.json), "dataset" (meta.json), "interact" (recorded sessions in
    MODEL/PARTICIPANT/summary.json, demo/loop/session_record.py), or None."""
    if (folder / "summary.json").is_file():
        return "demo"
    if (folder / "meta.json").is_file():
        return "dataset"
    if interact_sessions(folder):
        return "interact"
    return None


def _not_a_session(folder: Path) -> str:
    if any((folder / m).is_dir() and any((folder / m).glob("*_first_person.png")) for m in MODELS):
        return (f"{folder} holds preview images only, without the recorded sessions that mrfetch interact "
                "--renders now writes (DIR/MODEL/PARTICIPANT): interact records no rows here, so there is nothing "
                "to replay; run mrfetch interact --renders again, or view a mrfetch demo folder or a dataset")
    return f"{folder} is neither a mrfetch demo folder (summary.json) nor a dataset folder (meta.json)"


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except KeyboardInterrupt:  # Ctrl-C while the timeline is built: no traceback
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


def _run(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    folder = args.session
    if not folder.exists():
        return _error(f"no session at {folder}")
    if not folder.is_dir():
        return _error(f"{folder} is not a folder (a mrfetch demo folder or a dataset folder)")
    kind = session_kind(folder)
    if kind is None:
        return _error(_not_a_session(folder))
    if kind == "demo" and (args.participant is not None or args.model is not None):
        return _error("--participant and --model are for a dataset or interact folder; a mrfetch demo folder has "
                      "its participant and model")
    if not args.fps > 0:
        return _error(f"--fps must be > 0, got {args.fps}")
    if args.export is None:
        problem = port_problem(args.host, args.port)
        if problem:
            return _error(problem)
        if not is_loopback(args.host):
            print(f"{PROG}: warning: serving on {args.host}: anyone who can reach this address and port sees "
                  "the session (the page has no login)", file=sys.stderr)
    if VIEW_MISSING is not None:
        return _error(f"the browser view needs the 'view' extra: pip install \".[view]\" ({VIEW_MISSING})")
    say = lambda s: print(f"  {s}", flush=True)  # noqa: E731
    what = {"demo": "mrfetch demo folder", "interact": "mrfetch interact --renders folder", "dataset": "dataset"}
    print(f"{PROG}: {folder} ({what[kind]})", flush=True)
    try:
        if kind == "demo":
            timeline = demo_timeline(folder, args.request, progress=say, vocabulary=args.vocabulary)
        elif kind == "interact":
            timeline = demo_timeline(interact_session(folder, args.model, args.participant), args.request,
                                     progress=say, vocabulary=args.vocabulary)
        else:
            timeline = dataset_timeline(folder, args.participant, args.request, model=args.model or DATASET_MODEL,
                                        seed=args.seed, threshold=args.threshold, progress=say,
                                        vocabulary=args.vocabulary)
    except (SourceError, ValueError) as exc:  # SourceError: the session; ValueError: the fit (too few people, ...)
        return _error(str(exc))
    at = args.at if args.at is not None else (timeline.guesses[0].t if timeline.guesses else timeline.start_t)
    print(f"  {timeline.title}: {len(timeline.rows)} rows, {len(timeline.guesses)} guess(es), "
          f"{timeline.end_t:.2f} s; ready in {time.perf_counter() - t0:.1f} s", flush=True)
    if args.export is not None:
        return _export(timeline, args)
    return _serve(timeline, args, at, t0)


def _export(timeline, args) -> int:
    try:
        path = export_html(timeline, args.export, fps=args.fps)
    except FileNotFoundError as exc:  # viser installed without its built client
        return _error(f"this viser has no bundled client to export with ({exc}); a static copy is not possible")
    print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB): open it in a browser, no Python needed "
          "(the 3D scene and its motion; the side panel is not part of a static copy, docs/view.md)")
    return 0


def _serve(timeline, args, at: float, t0: float) -> int:
    server = viser.ViserServer(host=args.host, port=args.port, verbose=False)
    if server.get_port() != args.port:  # viser moves on to the next free port; we do not
        server.stop()
        return _error(f"port {args.port} on {args.host} is in use (choose another with --port)")
    page = ViewerPage(server, timeline)
    page.show(at)
    url_host = f"[{args.host}]" if ":" in args.host else args.host
    print(f"{PROG}: serving http://{url_host}:{args.port} ({time.perf_counter() - t0:.1f} s after start); "
          "Ctrl-C to stop", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        page.close()
        server.stop()
    return 0
