"""The ``mrfetch`` commands' argument types, defined once, and the one way every
command reads its dataset argument (a folder, or the default data)."""
from __future__ import annotations

import argparse
import sys

from demo.default_data import default_dataset
from demo.participants.protocol import load_factory
from fusion.config import check_models, check_threshold
from fusion.data import Dataset
from fusion.data.reader import inspect_dataset
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary, VocabularyError

VOCABULARY_HELP = ("a vocabulary file extending the default synonym table: one 'KIND: WORD WORD ...' group a "
                   "line, KIND colour, shape, size or deictic, and 'spatial: RELATION = phrase, phrase ...' lines "
                   "(docs/model.md, 'Words' and 'Spatial language')")


def threshold_arg(text: str) -> float:
    """A decision threshold in (0, 1] (fusion.config.check_threshold)."""
    try:
        return check_threshold(text, "the threshold")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _int_at_least(text: str, minimum: int, expected: str, too_small: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
    if v < minimum:
        raise argparse.ArgumentTypeError(f"{too_small}, got {v}")
    return v


def seed_arg(text: str) -> int:
    """A random seed: an integer >= 0."""
    return _int_at_least(text, 0, "a non-negative integer", "the seed must be >= 0")


def port_arg(text: str) -> int:
    """A TCP port, 1..65535."""
    port = _int_at_least(text, 1, "a port number", "a port must be in 1..65535")
    if port > 65535:
        raise argparse.ArgumentTypeError(f"a port must be in 1..65535, got {text!r}")
    return port


def positive_arg(text: str) -> int:
    """An integer >= 1 (a count)."""
    return _int_at_least(text, 1, "a positive integer", "expected a positive integer")


def models_arg(text: str) -> tuple[str, ...]:
    """A comma-separated list of models (fusion.config.check_models: the paper's order)."""
    try:
        return check_models(m.strip() for m in text.split(",") if m.strip())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def positive_float_arg(text: str) -> float:
    """A finite number > 0 (a tolerance: dB, pixels)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (0.0 < v < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


def non_negative_arg(text: str) -> float:
    """A finite number >= 0 (a time in seconds)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}") from None
    if not (0.0 <= v < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return v


def jobs_arg(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer or -1, got {text!r}") from None
    if v == 0 or v < -1:
        raise argparse.ArgumentTypeError(f"--jobs must be a positive integer or -1 (all cores), got {v}")
    return v


def person_model_arg(text: str) -> str:
    """``MODULE:FUNCTION``, a participant factory importable from the Python path
    (demo.participants.protocol.load_factory); kept as text so that worker
    processes import it themselves."""
    try:
        load_factory(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def vocabulary_arg(text: str) -> Vocabulary:
    """A vocabulary file (fusion.filter.vocabulary's format), read into the default
    table; a problem is reported as FILE:LINE: message."""
    try:
        return Vocabulary.from_file(text)
    except VocabularyError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_vocabulary_argument(parser: argparse.ArgumentParser) -> None:
    """``--vocabulary FILE``, the same on every command that fits a model."""
    parser.add_argument("--vocabulary", type=vocabulary_arg, default=DEFAULT_VOCABULARY, metavar="FILE",
                        help=VOCABULARY_HELP)


def size_arg(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 640x480, got {text!r}") from None
    if w < 8 or h < 8:
        raise argparse.ArgumentTypeError(f"size {text!r} is too small")
    return w, h


def read_dataset_arg(folder, command: str) -> Dataset | None:
    """For the ``mrfetch`` commands: the dataset at ``folder`` (the default
    simulated dataset when ``folder`` is None), or None after printing every
    problem to stderr as ``mrfetch COMMAND: FOLDER is not a valid dataset:`` and
    one indented ``FILE:LINE: COLUMN: message`` line each (the caller exits 2)."""
    if folder is None:
        folder = default_dataset("event")
    dataset, problems = inspect_dataset(folder)
    if dataset is None:
        print(f"mrfetch {command}: {folder} is not a valid dataset:", file=sys.stderr)
        for line in problems:
            print(f"  {line}", file=sys.stderr)
    return dataset
