"""``mrfetch simulate OUT``: write a simulated dataset folder (with truth.json); with
``--person-model MODULE:FUNCTION``, the people of that participant factory recorded by
a wizard that uses only the participant protocol (no truth.json; docs/simulator.md)."""
from __future__ import annotations

import argparse
import sys
import time

from demo.cli.args import jobs_arg, person_model_arg, seed_arg
from demo.participants.protocol_wizard import record_people_to
from demo.participants.simulate import simulate_to
from demo.participants.simulation_config import SAMPLING_EVENT, SceneConfig, SimulationConfig, SpeechConfig


def sampling_arg(value: str):
    """'event' or a positive rate in Hz."""
    if value == SAMPLING_EVENT:
        return value
    try:
        hz = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--sampling must be 'event' or a rate in Hz, got {value!r}") from None
    if not hz > 0 or hz != hz or hz == float("inf"):
        raise argparse.ArgumentTypeError(f"--sampling rate must be a positive number of Hz, got {value!r}")
    return int(hz) if hz.is_integer() else hz


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", metavar="OUT", help="dataset folder to write (created; an existing dataset folder "
                                                   "there is replaced whole, any other non-empty folder refused)")
    parser.add_argument("--participants", type=int, default=30, help="number of participants (default 30)")
    parser.add_argument("--requests", type=int, default=20, help="requests per participant (default 20)")
    parser.add_argument("--seed", type=seed_arg, default=0, help="random seed (default 0); same seed, same bytes")
    parser.add_argument("--sampling", type=sampling_arg, default=SAMPLING_EVENT,
                        help="'event' (a row per speech-hypothesis update and sensor change, default) or a rate in Hz")
    parser.add_argument("--no-timing-link", dest="timing_link", action="store_false",
                        help="null check: place intended fixations/pointing independently of speech")
    parser.add_argument("--objects", type=int, default=16, help="blocks per scene (even, at most 16; default 16)")
    parser.add_argument("--no-calibration", dest="calibration", action="store_false",
                        help="do not write calibration.csv")
    parser.add_argument("--compress", action="store_true", help="write the CSV files gzip-compressed")
    parser.add_argument("--jobs", type=jobs_arg, default=1, metavar="J",
                        help="simulate participants in J worker processes (-1: all cores; default 1); "
                             "the same bytes for any J")
    parser.add_argument("--unknown-synonyms", type=float, default=0.0, metavar="P",
                        help="probability that a person names an attribute with a synonym that is not in the "
                             "robot's default keyword table (SpeechConfig.p_unknown_synonym; default 0)")
    parser.add_argument("--spatial-share", type=float, default=0.0, metavar="S",
                        help="share of a person's rounds with a spatial phrase that is true of the target "
                             "('the left one', 'near the robot', 'next to the blue one'; relative or absolute, "
                             "now and then the wrong side; SpeechConfig.spatial_share; default 0: today's "
                             "phrases, unrelated to the target)")
    parser.add_argument("--person-model", type=person_model_arg, default=None, metavar="MODULE:FUNCTION",
                        help="record the people of this participant factory make_participant(index, seed) "
                             "(indices 0..N-1, --seed) with a wizard that uses only the participant protocol; "
                             "no truth.json (default: the project's simulator and its wizard, docs/simulator.md)")


def run(args: argparse.Namespace) -> int:
    if not 0.0 <= args.spatial_share <= 1.0:
        print(f"mrfetch simulate: error: --spatial-share must be a share from 0 to 1, got {args.spatial_share:g}",
              file=sys.stderr)
        return 2
    try:
        cfg = SimulationConfig(participants=args.participants, requests=args.requests, sampling=args.sampling,
                               timing_link=args.timing_link, calibration=args.calibration,
                               scene=SceneConfig(n_objects=args.objects),
                               speech=SpeechConfig(p_unknown_synonym=args.unknown_synonyms,
                                                   spatial_share=args.spatial_share))
        if args.objects % cfg.scene.copies or not 2 <= args.objects <= 16:
            raise ValueError(f"--objects must be an even number from 2 to 16, got {args.objects}")
    except ValueError as exc:
        print(f"mrfetch simulate: error: {exc}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    if args.person_model is not None:
        return _run_person_model(args, cfg, start)
    try:  # all or nothing: killed midway, OUT is left absent, as it was, or complete
        folder = simulate_to(args.out, cfg, args.seed, compress=args.compress, jobs=args.jobs)
    except ValueError as exc:  # e.g. OUT holds files that are not a dataset
        print(f"mrfetch simulate: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {folder} ({cfg.participants} participants x {cfg.requests} requests, sampling "
          f"{cfg.sampling}, seed {args.seed}) in {time.perf_counter() - start:.1f} s")
    return 0


def _run_person_model(args: argparse.Namespace, cfg: SimulationConfig, start: float) -> int:
    # These options shape the project's simulated people; a factory makes its own.
    own = [opt for opt, given in (("--sampling", args.sampling != SAMPLING_EVENT),
                                  ("--no-timing-link", not args.timing_link),
                                  ("--objects", args.objects != SceneConfig().n_objects),
                                  ("--spatial-share", args.spatial_share != 0.0)) if given]
    if own:
        print(f"mrfetch simulate: error: {', '.join(own)} configure the project's simulated people; with "
              "--person-model the factory makes the people (drop the option, or drop --person-model)",
              file=sys.stderr)
        return 2
    try:  # all or nothing, as above
        folder = record_people_to(args.out, args.person_model, cfg.participants, cfg.requests, args.seed,
                                  calibration=cfg.calibration, compress=args.compress, wizard=cfg.wizard)
    except ValueError as exc:  # ParticipantError (a bad person or row), or OUT holds files that are not a dataset
        print(f"mrfetch simulate: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {folder} ({cfg.participants} participants x {cfg.requests} requests of {args.person_model}, "
          f"protocol wizard, seed {args.seed}) in {time.perf_counter() - start:.1f} s")
    return 0
