"""``mrfetch live [DATASET] --participant P``: the robot for a real person with a
headset (``mrfetch-live/1`` over LSL, docs/live.md).  It finds P's streams (exit 2
naming those missing after ``--wait``), reads the scene and calibration from the
session stream, fits (or loads) the model on DATASET without P's recordings, then
runs every request through ``interact``'s request loop, publishing the robot's
events, until ``session_end``; prints a line per event and writes a JSON summary."""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
from multiprocessing import resource_tracker
from pathlib import Path

from demo.cli.args import (
    add_vocabulary_argument,
    port_arg,
    positive_float_arg,
    read_dataset_arg,
    seed_arg,
    threshold_arg,
)
from demo.live import lsl
from demo.live.participant import HOLD_S
from demo.live.robot import PickWorker, RobotEvents
from demo.live.session import MissingStreams, connect, run_session
from demo.loop.commit_policy import FORCED_AFTER_S, ThresholdPolicy
from demo.loop.cost_policy import fit_cost_policies
from demo.loop.interactive import InteractConfig, person_calibration
from demo.loop.fitting import fit_models, live_filter, model_kind
from demo.participants.protocol_checks import ParticipantError, person_objects
from demo.view.live import SessionView
from fusion.config import DEFAULT_THRESHOLD, MODELS, FilterConfig
from fusion.data import atomic

POLICIES = ("threshold", "cost")
_LOKY_TRACKER_QUIET = "ignore::UserWarning:joblib.externals.loky.backend.resource_tracker"
DEFAULT_MODEL = "bf+tp+oa"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", metavar="DATASET", nargs="?",
                        help="dataset the model is fitted on, without P's recordings (default: the default data)")
    parser.add_argument("--participant", required=True, metavar="P",
                        help="the person's participant_id (desc/participant of their streams)")
    parser.add_argument("--model", choices=MODELS, default=DEFAULT_MODEL, help=f"model (default {DEFAULT_MODEL})")
    add_vocabulary_argument(parser)
    parser.add_argument("--policy", choices=POLICIES, default="threshold",
                        help="when to commit: threshold (default) or cost (docs/interactive.md)")
    parser.add_argument("--threshold", type=threshold_arg, default=DEFAULT_THRESHOLD,
                        help=f"voluntary decision threshold (default {DEFAULT_THRESHOLD:g})")
    parser.add_argument("--forced-after", type=positive_float_arg, default=FORCED_AFTER_S, metavar="S",
                        help=f"forced decision after S s of silence (default {FORCED_AFTER_S:g})")
    parser.add_argument("--seed", type=seed_arg, default=0, help="seed of the fit and the planner (default 0)")
    parser.add_argument("--planning-time", type=float, default=None, metavar="S",
                        help="robot time counted for planning a pick (default: as measured when first planned)")
    parser.add_argument("--record", metavar="DIR", type=Path,
                        help="record the session as a mrfetch-dataset/1 folder (rewritten after every request)")
    parser.add_argument("--renders", metavar="DIR", type=Path, help="render every preview into DIR (off the loop)")
    parser.add_argument("--json", metavar="OUT", type=Path, help="write the session's JSON summary to OUT")
    parser.add_argument("--wait", type=positive_float_arg, default=10.0, metavar="S",
                        help="seconds to wait for the person's streams (default 10)")
    parser.add_argument("--hold", type=positive_float_arg, default=HOLD_S * 1000, metavar="MS",
                        help="longest a row waits for a stream stamped with the previous row's time, ms "
                             f"(default {HOLD_S * 1000:g})")
    parser.add_argument("--no-cache", action="store_true", help="refit the model and replan the picks")
    parser.add_argument("--quiet", action="store_true", help="no event lines")
    parser.add_argument("--view", action="store_true",
                        help="follow the session in the browser (mrfetch view's page, the 'view' extra), served "
                             "off the filter's path at --view-host:--view-port (docs/view.md)")
    parser.add_argument("--view-host", default="127.0.0.1", help="where --view serves (default 127.0.0.1)")
    parser.add_argument("--view-port", type=port_arg, default=8080, help="--view's port (default 8080)")


def _error(msg: str) -> int:
    print(f"mrfetch live: error: {msg}", file=sys.stderr)
    return 2


@contextlib.contextmanager
def _workers_spared_ctrl_c():
    """Worker processes started meanwhile (joblib's, calibrating for the fit) start with
    SIGINT blocked, a mask they keep: a Ctrl-C at the terminal reaches the whole process
    group, and would otherwise stop each of them mid-import with a traceback of its own.
    This process still gets it (another of its threads takes the signal, Python raises
    KeyboardInterrupt here as ever) and joblib ends the workers when the fit is abandoned."""
    # multiprocessing's resource tracker, which joblib starts before its first worker, unblocks
    # SIGINT once it is up (Python < 3.14): up first, it leaves the mask alone
    resource_tracker.ensure_running()
    # loky's resource tracker (a process joblib starts now) warns at exit about the semaphore of
    # a pool that the Ctrl-C abandoned, then removes it: nothing the operator can act on
    warnings_before = os.environ.get("PYTHONWARNINGS")
    os.environ["PYTHONWARNINGS"] = ",".join(w for w in (warnings_before, _LOKY_TRACKER_QUIET) if w)
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
        if warnings_before is None:
            os.environ.pop("PYTHONWARNINGS", None)
        else:
            os.environ["PYTHONWARNINGS"] = warnings_before


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except KeyboardInterrupt:  # outside the session (it handles its own): while connecting, fitting, planning
        print("mrfetch live: interrupted (Ctrl-C); no session, no summary written", file=sys.stderr)
        return 130


def _run(args: argparse.Namespace) -> int:
    try:
        lsl.check_participant_id(args.participant)
    except ValueError as exc:
        return _error(f"--participant: {exc}")
    if args.planning_time is not None and not args.planning_time >= 0:
        return _error(f"--planning-time must be >= 0, got {args.planning_time}")
    say = (lambda s: None) if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    pid = args.participant
    say(f"waiting up to {args.wait:g} s for {pid}'s streams ...")
    errors: list[str] = []
    try:
        person = connect(pid, args.wait, args.hold / 1000.0, on_error=lambda m: errors.append(m))
    except MissingStreams as exc:
        return _error(f"{exc}: missing {', '.join(exc.missing)}")
    except ValueError as exc:
        return _error(str(exc))
    try:
        objects = person_objects(person)
        calibration = person_calibration(person)
    except ParticipantError as exc:
        person.close()
        return _error(f"the session stream's desc: {exc}")
    person.objects = objects
    # the scene's picks are planned while the model is fitted (the planner's thread)
    worker = PickWorker(objects, args.seed, args.planning_time, cache=not args.no_cache, renders=args.renders,
                        threshold=args.threshold)
    view = None
    try:
        dataset = read_dataset_arg(args.dataset, "live")
        if dataset is None:
            return 2
        exclude = pid if pid in dataset.participants else None
        fconfig = FilterConfig(threshold=args.threshold)
        say(f"fitting {args.model} on {dataset.source or 'the default data'}"
            + (f" without {pid}'s recordings" if exclude else ""))
        with _workers_spared_ctrl_c():
            fitted = fit_models(dataset, model_kind(args.model), exclude=exclude, config=fconfig, seed=args.seed,
                                cache=not args.no_cache, progress=say, vocabulary=args.vocabulary)
            if args.policy == "cost":
                train = dataset.subset([p for p in dataset.participants if p != pid])
                policy = fit_cost_policies(train, {args.model: fitted}, fconfig, cache=not args.no_cache,
                                           vocabulary=args.vocabulary)[args.model]
            else:
                policy = ThresholdPolicy(args.threshold)
        config = InteractConfig(forced_after_s=args.forced_after, seed=args.seed, planning_time_s=args.planning_time)
        filt = live_filter(objects, fitted, calibration, args.model, fconfig, vocabulary=args.vocabulary)
        if not worker.wait_warm(0):
            say("planning the scene's picks ...")
            worker.wait_warm()  # a commit then finds its plan ready
        if args.view:
            if args.view_host not in ("127.0.0.1", "localhost", "::1"):
                print(f"mrfetch live: warning: --view-host {args.view_host}: the page is served beyond this machine",
                      file=sys.stderr)
            view = SessionView(host=args.view_host, port=args.view_port, waypoints=worker.publish_guess, say=say)
        events = RobotEvents(pid, say=say)
        for m in errors:  # errors before the robot stream existed
            events.error(m)
        person.on_error = events.error
        say(f"connected to {pid}: {len(objects)} objects, {len(person.calibration)} calibration rows; "
            "robot stream up")
        try:
            result = run_session(person, filt, policy, events, worker, model=args.model, config=config,
                                 record=args.record, say=say, observers=[view] if view is not None else ())
        except ParticipantError as exc:
            return _error(str(exc))
    except KeyboardInterrupt:
        worker.close(cancel=True)  # what is still queued (the scene's plans) is dropped
        raise
    finally:
        worker.close()  # after the session: once the renders asked for are written
        person.close()
        if view is not None:
            view.close()
    doc = result.summary()
    doc.update(dataset=str(dataset.source), policy=policy.describe(), forced_after_s=args.forced_after)
    text = json.dumps(doc, indent=2, allow_nan=False, default=str) + "\n"
    if args.json is not None:
        atomic.write_text(args.json, text)
        say(f"wrote {args.json}")
    else:
        sys.stdout.write(text)
    if args.record is not None:
        say(f"recording: {result.recording or '(nothing recorded)'} ({result.recorded_requests} requests)")
    if result.ended == "interrupt":
        return 130
    return 0
