"""``mrfetch demo``: the closed-loop demo (docs/demo.md).

Replays a participant's requests through the filter, and at each commit plans the
pick, renders the mixed-reality preview and takes the participant's answer from
the recording.  With no arguments: the default simulated data, its first
participant, 3 requests, BF+TP+OA, seed 0.  Writes per attempt a first-person and
an overview PNG (and the plan as .npz), a clip of the first right pick, and
summary.json / summary.md into --out (default renders/demo); prints a table per
request.
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

from demo.cli.args import (
    add_vocabulary_argument,
    non_negative_arg,
    person_model_arg,
    positive_arg,
    read_dataset_arg,
    seed_arg,
    threshold_arg,
)
from demo.loop import session_report as summary
from demo.loop.commit_policy import ThresholdPolicy
from demo.loop.fitting import fit_filter, fit_models, model_kind
from demo.loop.interactive import InteractConfig, ParticipantError
from demo.loop.interactive_robot import RenderConfig
from demo.loop.interactive_session import DEFAULT_PERSON_MODEL, run_demo_session
from demo.loop.session import REPLAYED, run_session, select_requests
from demo.participants.protocol import load_factory
from fusion.config import DEFAULT_THRESHOLD, MODELS, FilterConfig

DEFAULT_OUT = Path("renders") / "demo"
# On the built-in data, the requests the demo shows by default (README, docs/demo.md):
# p01's request 0 is right at the first attempt, 9 has a wrong guess, its exclusion and
# a right second one, 14 two wrong guesses before the right one; so a newcomer sees the
# protocol, not only first-attempt successes.  On any other dataset: the first 3.
SHOWCASE_REQUESTS = (0, 9, 14)
DEFAULT_REQUESTS = 3


def requests_arg(text: str) -> int | tuple[int, ...]:
    """``--requests``: a count N (the first N requests) or request ids ``ID,ID,...``."""
    if "," not in text:
        return positive_arg(text)
    try:
        ids = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--requests must be a count N or request ids ID,ID,..., "
                                         f"got {text!r}") from None
    if any(i < 0 for i in ids):
        raise argparse.ArgumentTypeError(f"request ids are >= 0, got {text!r}")
    return ids


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dataset", metavar="DIR",
                        help="dataset folder (mrfetch-dataset/1); default: the default simulated data "
                             "(30 participants x 20 requests, seed 0), generated on first use")
    parser.add_argument("--participant", metavar="ID", help="participant id (default: the dataset's first)")
    parser.add_argument("--requests", type=requests_arg, default=None, metavar="N|ID,ID,...",
                        help="the participant's first N requests, or these request ids (default: on the built-in "
                             f"data p01's requests {','.join(map(str, SHOWCASE_REQUESTS))}, which show a wrong "
                             f"guess and its exclusion; otherwise the first {DEFAULT_REQUESTS})")
    parser.add_argument("--model", choices=MODELS, default="bf+tp+oa", help="fusion model (default bf+tp+oa)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
                        help=f"session folder (default {DEFAULT_OUT})")
    parser.add_argument("--seed", type=seed_arg, default=0,
                        help="seed of the planner and of the temporal priors' fit (default 0)")
    parser.add_argument("--threshold", type=threshold_arg, default=DEFAULT_THRESHOLD,
                        help=f"voluntary decision threshold (default {DEFAULT_THRESHOLD}, the paper's)")
    parser.add_argument("--planning-time", type=non_negative_arg, default=None, metavar="S",
                        help="robot time counted for planning a pick (default: the planning time measured when the "
                             "pick was first planned, cached per scene); a number makes the timeline independent of "
                             "the machine")
    parser.add_argument("--clip", choices=("first", "all", "none"), default="first",
                        help="clip of the first right pick (default), of every right pick, or none")
    parser.add_argument("--no-overview", action="store_true", help="only the first-person PNG per attempt")
    parser.add_argument("--no-execute", action="store_true", help="do not run right picks in physics")
    add_vocabulary_argument(parser)
    parser.add_argument("--no-cache", action="store_true",
                        help="refit the models instead of reusing the ones cached for this dataset and participant")
    parser.add_argument("--interactive", action="store_true",
                        help="a live session: the participant is a simulated person (--person-model) who reacts to "
                             "the robot's own previews, instead of the recording (docs/interactive.md); the table "
                             "shows what the person said after each preview")
    parser.add_argument("--person-model", type=person_model_arg, default=None, metavar="MODULE:FUNCTION",
                        help=f"with --interactive: the participant factory (default {DEFAULT_PERSON_MODEL}); the "
                             "person is the factory's index of --participant in the dataset, with seed --seed")


def _requests_text(requests) -> str:
    if isinstance(requests, int):
        return f"{requests} request(s)"
    return "requests " + ", ".join(map(str, requests))


def _error(msg: str) -> int:
    print(f"mrfetch demo: error: {msg}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    dataset = read_dataset_arg(args.dataset, "demo")
    if dataset is None:
        return 2
    folder = Path(dataset.source)
    pid = args.participant or dataset.participants[0]
    if pid not in dataset.participants:
        return _error(f"no participant {pid!r} in {folder}; participants: {', '.join(dataset.participants)}")
    if args.requests is None:
        showcase = args.dataset is None and args.participant is None and not args.interactive
        args.requests = SHOWCASE_REQUESTS if showcase else DEFAULT_REQUESTS
    try:
        select_requests(dataset, pid, args.requests)
    except ValueError as exc:
        return _error(str(exc))
    if args.interactive:
        if not isinstance(args.requests, int):
            return _error("--interactive takes a count of live requests (--requests N), not request ids")
        return _interactive(args, dataset, pid, t0)
    if args.person_model:
        return _error("--person-model is used with --interactive")
    print(f"mrfetch demo: {pid} of {folder} ({len(dataset.participants)} participants), model {args.model}, "
          f"{_requests_text(args.requests)}, seed {args.seed}; read in {time.perf_counter() - t0:.1f} s", flush=True)
    config = FilterConfig(threshold=args.threshold)  # the fit's (BF+TP+OA* chooses its adaptation at it)
    try:
        filt = fit_filter(dataset, pid, args.model, config=config, seed=args.seed, cache=not args.no_cache,
                          progress=lambda s: print(f"  {s}", flush=True), vocabulary=args.vocabulary)
    except ValueError as exc:
        return _error(str(exc))
    print(f"  models ready after {time.perf_counter() - t0:.1f} s (fitted on the other "
          f"{len(dataset.participants) - 1} participants)\n", flush=True)
    objects = {row["object_id"]: row for row in (dataset.objects_of(pid).row(i)
                                                 for i in range(len(dataset.objects_of(pid))))}

    def show(req):
        sys.stdout.write(summary.request_text(req, objects) + f"  ({req.wall_s:.1f} s)\n\n")
        sys.stdout.flush()

    summary.remove_summary(args.out)  # until this session's summary is written, there is none
    loop = replace(REPLAYED, seed=args.seed, planning_time_s=args.planning_time)
    session = run_session(dataset, pid, filt, args.out, requests=args.requests, policy=ThresholdPolicy(args.threshold),
                          config=_render_config(args), loop=loop, model=args.model, cache=not args.no_cache,
                          on_request=show)
    return _finish(args, session, objects, folder, t0)


def _render_config(args) -> RenderConfig:
    return RenderConfig(clip=args.clip, overview=not args.no_overview, execute=not args.no_execute)


def _finish(args, session, objects: dict, folder: Path, t0: float) -> int:
    session.meta.update(dataset=str(folder), seed=args.seed, total_wall_s=time.perf_counter() - t0)
    js, md = summary.write_summary(session, objects)
    tot = summary.totals(session)
    print(f"{tot['n_requests']} request(s): {tot['n_attempts']} attempt(s), {tot['n_wrong']} wrong, outcomes "
          + ", ".join(f"{k} {v}" for k, v in tot["outcomes"].items())
          + f"; robot time {tot['robot_time_s']:.2f} s")
    for path in [js, md, *session.clips]:
        print(f"wrote {path}")
    if args.clip != "none" and not session.clips:
        print("no clip: no request was resolved by a right guess that could be planned")
    print(f"previews: {args.out}/*_first_person.png ({tot['n_previews']})")
    print(f"time: {time.perf_counter() - t0:.1f} s")
    return 0


def _interactive(args, dataset, pid: str, t0: float) -> int:
    """--interactive: the models fitted on the other participants, as the replayed
    demo's; the person is participant ``pid``'s index from the factory."""
    folder = Path(dataset.source)
    person_model = args.person_model or DEFAULT_PERSON_MODEL
    try:
        load_factory(person_model)
    except ValueError as exc:
        return _error(str(exc))
    index = dataset.participants.index(pid)
    print(f"mrfetch demo --interactive: person {index} of {person_model} (seed {args.seed}), models fitted on "
          f"the other participants of {folder}, model {args.model}, {args.requests} live request(s)", flush=True)
    config = FilterConfig(threshold=args.threshold)
    fitted = fit_models(dataset, model_kind(args.model), exclude=pid, config=config, seed=args.seed,
                        cache=not args.no_cache, progress=lambda s: print(f"  {s}", flush=True),
                        vocabulary=args.vocabulary)
    try:
        session = run_demo_session(person_model, index, args.seed, fitted, args.model, args.requests, args.out,
                                   policy=ThresholdPolicy(args.threshold), session_config=_render_config(args),
                                   config=InteractConfig(seed=args.seed, planning_time_s=args.planning_time),
                                   filter_config=config, cache=not args.no_cache, vocabulary=args.vocabulary)
    except ParticipantError as exc:
        return _error(str(exc))
    objects = {o["object_id"]: o for o in (dataset.objects_of(pid).row(i) for i in range(len(dataset.objects_of(pid))))}
    if session.participant_id != pid:
        objects = {}  # another table: describe blocks by id only
    for req in session.requests:
        sys.stdout.write(summary.request_text(req, objects) + "\n")
    return _finish(args, session, objects, folder, t0)
