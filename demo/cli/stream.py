"""``mrfetch stream``: the headset stand-in.  It publishes a participant (the
simulated reactive people, any ``--person-model`` factory, or a recording replayed
with ``--replay``) as the person's ``mrfetch-live/1`` streams in real time, waits
for the robot (``mrfetch live``), shows the robot's guesses to the person and
prints each request's outcome as the person saw it (docs/live.md)."""
from __future__ import annotations

import argparse
import sys

from demo.cli.args import person_model_arg, positive_arg, positive_float_arg, read_dataset_arg, seed_arg
from demo.live.headset import Headset
from demo.loop.interactive import person_targets
from demo.loop.interactive_session import DEFAULT_PERSON_MODEL
from demo.participants.protocol import load_factory
from demo.participants.protocol_checks import ParticipantError, make_person, person_objects
from demo.participants.replay import ReplayParticipant


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", metavar="DATASET", nargs="?",
                        help="with --replay and no folder after it: the recordings to replay")
    who = parser.add_mutually_exclusive_group()
    who.add_argument("--person-model", type=person_model_arg, metavar="MODULE:FUNCTION",
                     help=f"participant factory make_participant(index, seed) (default {DEFAULT_PERSON_MODEL})")
    who.add_argument("--replay", nargs="?", const="", metavar="DATASET",
                     help="replay a recorded participant of DATASET (needs --participant)")
    parser.add_argument("--participant", metavar="P", help="with --replay: the recorded participant_id")
    parser.add_argument("--index", type=int, default=0, metavar="I",
                        help="with --person-model: the person's index (0-based; default 0)")
    parser.add_argument("--seed", type=seed_arg, default=0, help="the factory's seed and the targets' (default 0)")
    parser.add_argument("--requests", type=positive_arg, default=3, metavar="N", help="requests (default 3)")
    parser.add_argument("--rate", type=float, default=0.0, metavar="HZ",
                        help="nominal rate declared on the head and hand streams (default 0: irregular)")
    parser.add_argument("--wait", type=positive_float_arg, default=60.0, metavar="S",
                        help="seconds to wait for the robot's stream (default 60)")
    parser.add_argument("--settle", type=float, default=2.0, metavar="S",
                        help="seconds between the robot stream's appearance and the first request (default 2)")


def _error(msg: str) -> int:
    print(f"mrfetch stream: error: {msg}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    if args.replay is not None:
        folder = args.replay or args.dataset
        if not folder:
            return _error("--replay needs a DATASET (after it, or as the first argument)")
        if not args.participant:
            return _error("--replay needs --participant P")
        dataset = read_dataset_arg(folder, "stream")
        if dataset is None:
            return 2
        try:
            person = ReplayParticipant(dataset, args.participant)
        except ValueError as exc:
            return _error(str(exc))
    else:
        if args.participant:
            return _error("--participant is for --replay; a factory names its own person (--index)")
        if args.index < 0:
            return _error(f"--index must be >= 0, got {args.index}")
        spec = args.person_model or DEFAULT_PERSON_MODEL
        try:
            person = make_person(load_factory(spec), args.index, args.seed, spec)
        except (ValueError, ParticipantError) as exc:
            return _error(str(exc))
    try:
        objects = person_objects(person)
        targets = person_targets(person, objects, args.requests, args.seed)
    except ParticipantError as exc:
        return _error(str(exc))
    headset = Headset(person, rate=args.rate)
    pid = person.participant_id
    print(f"publishing {pid}'s streams; waiting up to {args.wait:g} s for the robot (mrfetch live --participant "
          f"{pid}) ...", file=sys.stderr, flush=True)
    if not headset.wait_for_robot(args.wait, args.settle):
        return _error(f"no mrfetch.robot stream for {pid} after {args.wait:g} s")
    try:
        seen = headset.run(targets)
    except KeyboardInterrupt:
        print("interrupted (Ctrl-C)", file=sys.stderr)
        return 130
    except ParticipantError as exc:
        return _error(str(exc))
    finally:
        headset.close()
    n = sum(s.reason == "confirmed" for s in seen)
    print(f"{pid}: {n} of {len(seen)} requests confirmed")
    return 0
