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

Checks for CI (docs/ci.md): ``--compare REF.png`` compares the ``--view`` image with a
reference (PSNR, worst region, a diff image) and checks that the ring and the guess
marker sit on the target and the guess; ``--update REF.png`` writes a new reference;
``--check MANIFEST.toml`` runs many such checks.  Exit status: 0 pass, 1 mismatch,
2 bad input.
"""
from __future__ import annotations

import argparse
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from demo.cli.args import (
    add_vocabulary_argument,
    positive_float_arg,
    read_dataset_arg,
    seed_arg,
    size_arg,
    threshold_arg,
)
from fusion.config import DEFAULT_THRESHOLD, check_threshold
from fusion.data.head_pose import head_pose_from_row
from fusion.evaluation.first_decision import filter_first_decision, wizard_first_decision
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary
from planner import PlanningError, World, plan_pick
from planner import preview as pv
from planner.preview import compare

EXIT_PASS, EXIT_MISMATCH, EXIT_BAD_INPUT = 0, 1, 2
EXIT_STATUS_HELP = ("exit status: 0 rendered (and every check passed), 1 a check failed (PSNR under --min-psnr, "
                    "or a marker not on its block), 2 bad input (dataset, request, reference or manifest)")
DEFAULT_RENDER_SIZE = (640, 480)


# name -> callable(dataset, request index, threshold) -> FirstDecision
DECISIONS: dict[str, Callable] = {"wizard": wizard_first_decision, "filter": filter_first_decision}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EXIT_STATUS_HELP
    parser.add_argument("dataset", nargs="?", help="dataset folder (mrfetch-dataset/1); not with --check")
    parser.add_argument("--participant", help="participant id (required unless --check)")
    parser.add_argument("--request", type=int, help="request id (required unless --check)")
    parser.add_argument("--out", default="renders", help="output folder (default: renders/)")
    parser.add_argument("--decision", default=None,
                        help="decision source: one of DECISIONS (default: 'filter' if registered, else 'wizard')")
    parser.add_argument("--size", type=size_arg, default=None,
                        help="image size WxH (default 640x480; with --compare, the reference's)")
    parser.add_argument("--frames", type=int, default=30, help="frames of the clip (0: no clip)")
    parser.add_argument("--threshold", type=threshold_arg, default=DEFAULT_THRESHOLD,
                        help=f"decision threshold of the filter, marked on the belief bars (default {DEFAULT_THRESHOLD})")
    parser.add_argument("--renderer", default="tiny", choices=("tiny", "egl", "auto"))
    parser.add_argument("--seed", type=seed_arg, default=0, help="planner seed")
    add_vocabulary_argument(parser)
    checks = parser.add_argument_group("checks against reference images (docs/ci.md)")
    checks.add_argument("--view", default=pv.CAMERAS[0], choices=pv.CAMERAS,
                        help=f"the image that --compare and --update use (default {pv.CAMERAS[0]})")
    what = checks.add_mutually_exclusive_group()
    what.add_argument("--compare", metavar="REF.png",
                      help="compare the --view image with this reference; writes VIEW_diff.png beside the render "
                           "and prints a verdict; exit 1 on a mismatch")
    what.add_argument("--update", metavar="REF.png", nargs="?", const="",
                      help="write the --view image as the new reference REF.png (with --check: every entry's "
                           "reference, no path); refused (exit 1) when a marker is not on its block")
    checks.add_argument("--check", metavar="MANIFEST.toml",
                        help="run every check of a manifest instead (docs/ci.md); one line per entry")
    checks.add_argument("--min-psnr", type=positive_float_arg, default=compare.DEFAULT_MIN_PSNR_DB, metavar="DB",
                        help=f"lowest PSNR that passes (default {compare.DEFAULT_MIN_PSNR_DB:g} dB, the same renderer; "
                             f"{compare.CROSS_RENDERER_MIN_PSNR_DB:g} dB across renderers)")
    checks.add_argument("--max-offset", type=positive_float_arg, default=None, metavar="PX",
                        help="largest distance in pixels between a marker's centre found in the image and where it "
                             f"projects (default {100 * compare.MAX_OFFSET_FRACTION:g} %% of the image width)")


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


def render_request(dataset, pid: str, rid: int, out, *, decision: str | None = None, size=DEFAULT_RENDER_SIZE,
                   frames: int = 30, renderer: str = "tiny", seed: int = 0,
                   threshold: float = DEFAULT_THRESHOLD, cameras=pv.CAMERAS, inspect: Callable | None = None,
                   vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> dict:
    """Renders the first decision of one request (the filter's words classified with
    ``vocabulary``); returns ``{"decision", "t", "plan_error", "files",
    "inspected", "planner"}`` (planner: "direct", "RRTConnect" or None without a plan).

    ``cameras``: the stills, in this order.  ``inspect(stage, camera, image, render_kwargs)``,
    when given, is called on each still while the stage is open; its results are
    ``inspected[camera]``."""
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
    files, inspected = [], {}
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
        for camera in cameras:
            img = pv.render_preview(stage, plan=plan, camera=camera, **common)
            files.append(pv.save_png(out / f"{stem}_{camera}.png", img))
            if inspect is not None:
                inspected[camera] = inspect(stage, camera, img, dict(common, plan=plan, camera=camera))
        if plan is not None and frames > 0:
            files.append(pv.render_clip(stage, plan, out / f"{stem}_clip.mp4", frames=frames, **common))
    return {"decision": dec, "t": float(row["t"]), "plan_error": plan_error, "files": files, "inspected": inspected,
            "planner": plan.planner if plan is not None else None}


def run(args: argparse.Namespace) -> int:
    if args.check is not None:
        return run_manifest(args)
    problem = single_render_problem(args)
    if problem:
        print(f"mrfetch render: {problem}")
        return EXIT_BAD_INPUT
    if args.compare is not None or args.update is not None:
        return run_single_check(args)
    dataset = read_dataset_arg(args.dataset, "render")
    if dataset is None:
        return EXIT_BAD_INPUT
    try:
        result = render_request(dataset, args.participant, args.request, args.out, decision=args.decision,
                                size=args.size or DEFAULT_RENDER_SIZE, frames=args.frames, renderer=args.renderer,
                                seed=args.seed, threshold=args.threshold, vocabulary=args.vocabulary)
    except (KeyError, ValueError) as exc:
        print(f"mrfetch render: {exc}")
        return EXIT_BAD_INPUT
    print_render(args.participant, args.request, result)
    return EXIT_PASS


def print_render(pid: str, rid: int, result: dict) -> None:
    dec = result["decision"]
    print(f"{pid} request {rid}: first decision ({dec.source}) at t = "
          f"{result['t']:.2f} s (row {dec.row}): guess {dec.guess_id}")
    if result["plan_error"]:
        print(f"no planned motion: {result['plan_error']}")
    for f in result["files"]:
        print(f)


def single_render_problem(args: argparse.Namespace) -> str:
    """What is missing or contradictory in a render without --check ("" if nothing)."""
    missing = [name for name, v in (("DATASET", args.dataset), ("--participant", args.participant),
                                    ("--request", args.request)) if v is None]
    if missing:
        return f"missing {', '.join(missing)}: give DATASET --participant P --request R, or --check MANIFEST.toml"
    if args.update == "":
        return "--update needs the reference's path (REF.png); without a path it goes with --check"
    return ""


# -- checks against reference images (docs/ci.md) -------------------------------------
@dataclass(frozen=True)
class RenderCheck:
    """One check: the ``view`` still of a request's first decision against ``reference``.

    ``size`` None: the reference's.  ``guess`` / ``target``: the objects the markers must
    be on (None: the decision's guess and the request's target, as rendered).  All but
    ``frames`` (the clip of a plain render) can be given in a manifest.
    """

    name: str
    dataset: Path
    participant: str
    request: int
    view: str
    reference: Path
    min_psnr: float = compare.DEFAULT_MIN_PSNR_DB
    max_offset_px: float | None = None
    size: tuple[int, int] | None = None
    renderer: str = "tiny"
    decision: str | None = None
    threshold: float = DEFAULT_THRESHOLD
    seed: int = 0
    frames: int = 0
    guess: str | None = None
    target: str | None = None


@dataclass(frozen=True)
class CheckResult:
    """The verdict of one check and what it produced."""

    ok: bool
    line: str
    render: dict  # what render_request returned


class BadInput(ValueError):
    """A check that cannot run: a bad manifest, reference, dataset or request (exit 2)."""


def load_reference(path: Path) -> np.ndarray:
    if not path.is_file():
        raise BadInput(f"no reference image {path}; write one deliberately with --update")
    try:
        return pv.load_png(path)
    except OSError as exc:
        raise BadInput(f"{exc}; write a new one with --update") from None


def render_check(check: RenderCheck, dataset, out, *, update: bool = False, all_views: bool = False) -> CheckResult:
    """Renders ``check.view`` (and then, with ``all_views``, the other stills and the clip
    of ``check.frames`` frames, as a plain render does) and checks it: against the
    reference unless ``update``, and its markers always.  With ``update``, writes the
    reference when the markers pass (never otherwise)."""
    reference = None if update else load_reference(check.reference)
    size = check.size
    if reference is not None:
        ref_size = (reference.shape[1], reference.shape[0])
        if size is not None and tuple(size) != ref_size:
            raise BadInput(f"the reference {check.reference} is {ref_size[0]}x{ref_size[1]} but the render is "
                           f"{size[0]}x{size[1]}; render at --size {ref_size[0]}x{ref_size[1]} or write a new "
                           "reference with --update")
        size = ref_size

    def inspect(stage, camera, image, kw):
        if camera != check.view:
            return None
        cam = pv.make_camera(camera, head_pose=kw["head_pose"], size=kw["size"])
        exclude = compare.marker_exclusions(
            stage.world, camera, guess_id=kw["guess_id"], target_id=kw["target_id"], beliefs=kw["beliefs"],
            speech_text=kw["speech_text"], head_pose=kw["head_pose"], size=kw["size"], threshold=kw["threshold"],
            has_plan=kw["plan"] is not None)
        return image, compare.check_markers(image, cam, stage.world, guess_id=check.guess or kw["guess_id"],
                                            target_id=check.target or kw["target_id"], exclude=exclude,
                                            max_offset_px=check.max_offset_px)

    # The checked view first: with EGL only a stage's first render is right (docs/rendering.md).
    cameras = (check.view, *(c for c in pv.CAMERAS if c != check.view)) if all_views else (check.view,)
    try:
        result = render_request(dataset, check.participant, check.request, out, decision=check.decision,
                                size=size or DEFAULT_RENDER_SIZE, frames=check.frames if all_views else 0,
                                renderer=check.renderer,
                                seed=check.seed, threshold=check.threshold, cameras=cameras, inspect=inspect)
    except (KeyError, ValueError) as exc:
        raise BadInput(exc.args[0] if isinstance(exc, KeyError) else str(exc)) from None
    image, markers = result["inspected"][check.view]
    if update:
        ok, line = compare.verdict_line(check.name, None, markers, min_psnr_db=check.min_psnr)
        if ok:
            pv.save_png(check.reference, image)  # written beside, then renamed
            line = f"UPDATED {check.reference}: {line.split(': ', 1)[1]}"
        else:
            line += f"; {check.reference} not written"
        return CheckResult(ok, line, result)
    comparison = compare.compare_images(image, reference)
    png = next(f for f in result["files"] if f.name.endswith(f"_{check.view}.png"))
    diff = pv.save_png(png.with_name(f"{png.stem}_diff.png"),
                       compare.diff_image(image, reference, comparison, markers))
    ok, line = compare.verdict_line(check.name, comparison, markers, min_psnr_db=check.min_psnr, diff_path=diff)
    return CheckResult(ok, line, result)


def run_single_check(args: argparse.Namespace) -> int:
    update = args.update is not None
    check = RenderCheck(name=f"{args.participant} r{args.request} {args.view}", dataset=Path(args.dataset),
                        participant=args.participant, request=args.request, view=args.view,
                        reference=Path(args.update if update else args.compare), min_psnr=args.min_psnr,
                        max_offset_px=args.max_offset, size=args.size or (DEFAULT_RENDER_SIZE if update else None),
                        renderer=args.renderer, decision=args.decision, threshold=args.threshold, seed=args.seed,
                        frames=args.frames)
    dataset = read_dataset_arg(args.dataset, "render")
    if dataset is None:
        return EXIT_BAD_INPUT
    try:
        res = render_check(check, dataset, args.out, update=update, all_views=True)
    except BadInput as exc:
        print(f"mrfetch render: {exc}")
        return EXIT_BAD_INPUT
    print_render(args.participant, args.request, res.render)
    print(res.line)
    return EXIT_PASS if res.ok else EXIT_MISMATCH


def _text(v):
    return v if isinstance(v, str) and v else None


def _count(v):
    return v if isinstance(v, int) and not isinstance(v, bool) and v >= 0 else None


def _threshold(v):
    try:
        return check_threshold(v)
    except ValueError:
        return None


def _positive(v):
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v < math.inf else None


def _size(v):
    try:
        return size_arg(v) if isinstance(v, str) else None
    except argparse.ArgumentTypeError:
        return None


# Manifest field -> (parse: value -> value or None when invalid, what it must be).
MANIFEST_FIELDS = {
    "name": (lambda v: v if _text(v) and "/" not in v else None, "a name without '/' (default P_rR_VIEW)"),
    "dataset": (_text, "a dataset folder (relative to the manifest)"),
    "participant": (_text, "a participant id"),
    "request": (_count, "a request id (an integer >= 0)"),
    "view": (lambda v: v if v in pv.CAMERAS else None, f"one of {', '.join(pv.CAMERAS)}"),
    "reference": (_text, "a PNG path (relative to the manifest)"),
    "min_psnr": (_positive, "a number of dB > 0"),
    "max_offset_px": (_positive, "a number of pixels > 0"),
    "size": (_size, "'WxH', such as '320x240'"),
    "renderer": (lambda v: v if v in pv.RENDERERS else None, f"one of {', '.join(pv.RENDERERS)}"),
    "decision": (_text, "a decision source (DECISIONS)"),
    "threshold": (_threshold, "a number in (0, 1]"),
    "seed": (_count, "an integer >= 0"),
    "guess": (_text, "an object id"),
    "target": (_text, "an object id"),
}
MANIFEST_REQUIRED = ("dataset", "participant", "request", "view", "reference")


def read_manifest(path) -> list[RenderCheck]:
    """The checks of a manifest (TOML: an optional ``[defaults]`` table and ``[[render]]``
    entries with the fields of :class:`RenderCheck`; paths relative to the manifest).
    BadInput names the entry and the field."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise BadInput(f"cannot read the manifest {path}: {exc.strerror or exc}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise BadInput(f"{path} is not valid TOML: {exc}") from None
    extra = set(doc) - {"defaults", "render"}
    if extra:
        raise BadInput(f"{path}: unknown table(s) {', '.join(sorted(extra))}; a manifest has [defaults] and "
                       "[[render]] entries (docs/ci.md)")
    defaults, entries = doc.get("defaults", {}), doc.get("render", [])
    if not isinstance(defaults, dict) or not isinstance(entries, list) or not entries:
        raise BadInput(f"{path}: no [[render]] entries (docs/ci.md shows the format)")
    checks, names = [], set()
    for i, raw in enumerate(entries):
        where = f"{path}: [[render]] entry {i + 1}"
        if not isinstance(raw, dict):
            raise BadInput(f"{where} is not a table")
        values = {**defaults, **raw}
        unknown = set(values) - set(MANIFEST_FIELDS)
        if unknown:
            raise BadInput(f"{where}: unknown field(s) {', '.join(sorted(unknown))}; "
                           f"fields: {', '.join(MANIFEST_FIELDS)}")
        missing = [k for k in MANIFEST_REQUIRED if k not in values]
        if missing:
            raise BadInput(f"{where}: missing {', '.join(missing)}")
        parsed = {}
        for key, value in values.items():
            parse, what = MANIFEST_FIELDS[key]
            parsed[key] = parse(value)
            if parsed[key] is None:
                raise BadInput(f"{where}: {key} must be {what}, got {value!r}")
        parsed.setdefault("name", f"{parsed['participant']}_r{parsed['request']}_{parsed['view']}")
        if parsed["name"] in names:
            raise BadInput(f"{where}: a second entry named {parsed['name']!r}; give each a unique name")
        names.add(parsed["name"])
        parsed["dataset"] = path.parent / parsed["dataset"]
        parsed["reference"] = path.parent / parsed["reference"]
        checks.append(RenderCheck(**parsed))
    return checks


# Options of one render that a manifest entry sets instead (its fields, or [defaults]).
PER_ENTRY_OPTIONS = ("size", "frames", "threshold", "renderer", "seed", "view", "decision", "min_psnr", "max_offset")


def manifest_overridden(args: argparse.Namespace) -> list[str]:
    """The per-render options given on the command line beside --check: the manifest would
    silently win over them, so they are refused (the parser's own defaults are the reference)."""
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return ["--" + dest.replace("_", "-") for dest in PER_ENTRY_OPTIONS
            if getattr(args, dest) != parser.get_default(dest)]


def run_manifest(args: argparse.Namespace) -> int:
    given = [name for name, v in (("DATASET", args.dataset), ("--participant", args.participant),
                                  ("--request", args.request), ("--compare", args.compare)) if v is not None]
    given += manifest_overridden(args)
    if given or args.update not in (None, ""):
        print(f"mrfetch render: --check takes everything from the manifest; drop {', '.join(given) or '--update REF'}"
              " (--update without a path rewrites every entry's reference; set per-render options in the"
              " manifest's entries or its [defaults] table, docs/ci.md)")
        return EXIT_BAD_INPUT
    try:
        checks = read_manifest(args.check)
    except BadInput as exc:
        print(f"mrfetch render: {exc}")
        return EXIT_BAD_INPUT
    update = args.update is not None
    datasets, counts = {}, {"passed": 0, "failed": 0, "bad input": 0}
    for check in checks:
        if check.dataset not in datasets:
            datasets[check.dataset] = read_dataset_arg(check.dataset, "render")
        dataset = datasets[check.dataset]
        try:
            if dataset is None:
                raise BadInput(f"{check.dataset} is not a valid dataset (see above)")
            res = render_check(check, dataset, Path(args.out) / check.name, update=update)
        except BadInput as exc:
            counts["bad input"] += 1
            print(f"ERROR {check.name}: {exc}")
            continue
        counts["passed" if res.ok else "failed"] += 1
        print(res.line)
    print(f"{len(checks)} checks: " + ", ".join(f"{n} {k}" for k, n in counts.items()))
    return EXIT_BAD_INPUT if counts["bad input"] else EXIT_MISMATCH if counts["failed"] else EXIT_PASS
