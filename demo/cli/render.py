"""``mrfetch render DATASET --participant P --request R [--out DIR]``: the preview
of one request's first decision, for inspection.

The decision (when, which object, with which beliefs) comes from a source in
DECISIONS (both live in fusion.evaluation.first_decision), chosen with
``--decision``, made with ``--threshold`` (default the filter's, also marked on the
preview's belief bars).  ``wizard`` takes the first row at which the recording's
``wizard_guess_id`` becomes non-empty or changes, and the wizard's guess there,
without beliefs; ``filter`` (BF+TP+OA) is the default when the dataset has at least
two participants (it learns leave-one-participant-out).

Writes ``P_rR_first_person.png``, ``P_rR_overview.png`` and a clip
``P_rR_clip.mp4`` (or ``.gif``) of the planned pick into DIR (default
``renders/``), and prints their paths.
"""
from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from demo.cli.args import add_vocabulary_argument, seed_arg, size_arg, threshold_arg
from fusion.config import DEFAULT_THRESHOLD
from fusion.data.head_pose import head_pose_from_row
from fusion.evaluation.first_decision import filter_first_decision, wizard_first_decision
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary


# name -> callable(dataset, request index, threshold) -> FirstDecision
DECISIONS: dict[str, Callable] = {"wizard": wizard_first_decision, "filter": filter_first_decision}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", help="dataset folder (mrfetch-dataset/1)")
    parser.add_argument("--participant", required=True, help="participant id")
    parser.add_argument("--request", required=True, type=int, help="request id")
    parser.add_argument("--out", default="renders", help="output folder (default: renders/)")
    parser.add_argument("--decision", default=None,
                        help="decision source: one of DECISIONS (default: 'filter' if registered, else 'wizard')")
    parser.add_argument("--size", type=size_arg, default=(640, 480), help="image size WxH (default 640x480)")
    parser.add_argument("--frames", type=int, default=30, help="frames of the clip (0: no clip)")
    parser.add_argument("--threshold", type=threshold_arg, default=DEFAULT_THRESHOLD,
                        help=f"decision threshold of the filter, marked on the belief bars (default {DEFAULT_THRESHOLD})")
    parser.add_argument("--renderer", default="tiny", choices=("tiny", "egl", "auto"))
    parser.add_argument("--seed", type=seed_arg, default=0, help="planner seed")
    add_vocabulary_argument(parser)


def _find_request(dataset, pid: str, rid: int) -> int:
    idx = dataset.requests.of_participant(pid)
    if len(idx) == 0:
        raise ValueError(f"no participant {pid!r} in {dataset.source or 'the dataset'}; "
                         f"participants: {', '.join(dataset.participants)}")
    for k in idx:
        if int(dataset.requests.request_id[k]) == rid:
            return int(k)
    have = ", ".join(str(int(dataset.requests.request_id[k])) for k in idx)
    raise ValueError(f"participant {pid!r} has no request {rid}; requests: {have}")


def render_request(dataset, pid: str, rid: int, out, *, decision: str | None = None, size=(640, 480),
                   frames: int = 30, renderer: str = "tiny", seed: int = 0,
                   threshold: float = DEFAULT_THRESHOLD, vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> dict:
    """Renders the first decision of one request (the filter's words classified with
    ``vocabulary``); returns ``{"decision", "plan_error", "files"}``."""
    from planner import PlanningError, World, plan_pick
    from planner import preview as pv

    # The filter learns leave-one-participant-out, so it needs another participant.
    name = decision or ("filter" if "filter" in DECISIONS and len(dataset.participants) > 1 else "wizard")
    if name not in DECISIONS:
        raise ValueError(f"unknown decision source {name!r}; choose from {', '.join(DECISIONS)}")
    k = _find_request(dataset, pid, rid)
    dec = (filter_first_decision(dataset, k, threshold, vocabulary=vocabulary) if name == "filter"
           else DECISIONS[name](dataset, k, threshold))
    row = dataset.request_rows(k).row(dec.row)
    objects = dataset.objects_of(pid)
    out = Path(out)
    files = []
    with World([objects.row(i) for i in range(len(objects))]) as world, pv.PreviewStage(world, renderer) as stage:
        plan, plan_error = None, ""
        try:
            plan = plan_pick(world, dec.guess_id, seed=seed)
        except PlanningError as exc:  # no plan: the preview shows no motion
            plan_error = str(exc)
        head = head_pose_from_row(row)  # None: tracking lost at that row, the nominal head pose
        common = dict(guess_id=dec.guess_id, target_id=str(row["target_id"]) or None, beliefs=dec.beliefs or None,
                      speech_text=str(row.get("speech_text", "")), head_pose=head, size=size, threshold=threshold)
        stem = f"{pid}_r{rid}"
        for camera in pv.CAMERAS:
            img = pv.render_preview(stage, plan=plan, camera=camera, **common)
            files.append(pv.save_png(out / f"{stem}_{camera}.png", img))
        if plan is not None and frames > 0:
            files.append(pv.render_clip(stage, plan, out / f"{stem}_clip.mp4", frames=frames, **common))
    return {"decision": dec, "t": float(row["t"]), "plan_error": plan_error, "files": files}


def run(args: argparse.Namespace) -> int:
    from demo.cli.args import read_dataset_arg

    dataset = read_dataset_arg(args.dataset, "render")
    if dataset is None:
        return 2
    try:
        result = render_request(dataset, args.participant, args.request, args.out, decision=args.decision,
                                size=args.size, frames=args.frames, renderer=args.renderer, seed=args.seed,
                                threshold=args.threshold, vocabulary=args.vocabulary)
    except (KeyError, ValueError) as exc:
        print(f"mrfetch render: {exc}")
        return 2
    dec = result["decision"]
    t = result["t"]
    print(f"{args.participant} request {args.request}: first decision ({dec.source}) at t = "
          f"{t:.2f} s (row {dec.row}): guess {dec.guess_id}")
    if result["plan_error"]:
        print(f"no planned motion: {result['plan_error']}")
    for f in result["files"]:
        print(f)
    return 0
