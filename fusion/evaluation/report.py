"""An :class:`~fusion.evaluation.metrics.Evaluation` as printed tables (the
paper's Tables 1 and 2), Markdown and JSON (the schema is in docs/evaluation.md)."""
from __future__ import annotations

import json
import math

from fusion.evaluation.metrics import PROTOCOLS, Evaluation, ProtocolSummary

MODEL_NAMES: dict[str, str] = {"bf": "BF", "bf+tp": "BF+TP", "bf+tp+oa": "BF+TP+OA", "bf+tp+oa*": "BF+TP+OA*",
                               "bf+tp+sl": "BF+TP+SL"}
PROTOCOL_TITLES: dict[str, str] = {
    "first": "Table 1: first attempt at disambiguating a request",
    "multiple": "Table 2: multiple attempts at disambiguating a request",
}
HEADER = ("Model", "Time (s)", "Accuracy", "# Attempts", "Forced")


def is_finite(x) -> bool:
    """A number that is neither missing (None), NaN nor infinite."""
    return x is not None and math.isfinite(x)


def nan_to_none(x):
    """``x`` with every float NaN or infinity, in nested dicts, lists and tuples,
    replaced by None: JSON has neither, so mrfetch writes them as null."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: nan_to_none(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [nan_to_none(v) for v in x]
    return x


def plus_minus(mean: float, se: float, fmt: str, unit: str = "", sign: str = "+-") -> str:
    """The cell "mean +- se", numbers in the format spec ``fmt`` ("-" without a mean,
    the mean alone without a standard error)."""
    if not is_finite(mean):
        return "-"
    s = f"{mean:{fmt}}{unit}"
    return s + (f" {sign} {se:{fmt}}{unit}" if is_finite(se) else "")


def p_text(p: float) -> str:
    if not is_finite(p):
        return "NaN"
    return f"{p:.4f}" if p >= 1e-4 else f"{p:.1e}"


def _num(x: float, fmt: str) -> str:
    return f"{x:{fmt}}" if is_finite(x) else "NaN"


def table_rows(ev: Evaluation, protocol: str) -> list[tuple[str, ...]]:
    rows = []
    for m in ev.models:
        s: ProtocolSummary = ev.summaries[m][protocol]
        rows.append((MODEL_NAMES.get(m, m), plus_minus(s.time_mean, s.time_se, ".2f"),
                     plus_minus(s.accuracy_mean, s.accuracy_se, ".2f", "%"),
                     _num(s.attempts_mean, ".2f"), _num(100 * s.forced_share, ".1f") + "%"))
    return rows


def ttest_rows(ev: Evaluation) -> list[tuple[str, ...]]:
    rows = []
    for t in ev.tests:
        hyp = f"{MODEL_NAMES.get(t.b, t.b)} {'>' if t.alternative == 'greater' else '<'} {MODEL_NAMES.get(t.a, t.a)}"
        rows.append((t.protocol, t.metric, hyp, str(t.n), _num(t.statistic, ".3f"), str(t.df), p_text(t.p), t.note))
    return rows


TTEST_HEADER = ("Protocol", "Metric", "H1 (one-tailed)", "n", "t", "df", "p", "Note")


def text_table(header, rows) -> str:
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    line = lambda r: "  ".join(f"{c:<{w}}" if i == 0 else f"{c:>{w}}" for i, (c, w) in enumerate(zip(r, widths)))  # noqa: E731
    return "\n".join([line(header), "  ".join("-" * w for w in widths), *(line(r).rstrip() for r in rows)])


def md_table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join(":--" if i == 0 else "--:" for i in range(len(header))) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def _intro(ev: Evaluation) -> str:
    n = len(next(iter(ev.summaries.values()))["first"].per_participant)
    return (f"dataset {ev.dataset}: {n} participants, leave one participant out, threshold {ev.threshold:g}; "
            "mean +- SE across participants; time in s from speech onset; Forced = share of decisions forced")


def text_report(ev: Evaluation) -> str:
    parts = [_intro(ev)]
    for proto in PROTOCOLS:
        parts += ["", PROTOCOL_TITLES[proto], text_table(HEADER, table_rows(ev, proto))]
    if ev.tests:
        parts += ["", "Paired one-tailed t-tests (scipy.stats.ttest_rel) on per-participant values",
                  text_table(TTEST_HEADER, ttest_rows(ev))]
    return "\n".join(parts) + "\n"


def markdown_report(ev: Evaluation) -> str:
    parts = ["# Evaluation", "", _intro(ev) + "."]
    for proto in PROTOCOLS:
        parts += ["", f"## {PROTOCOL_TITLES[proto]}", "", md_table(HEADER, table_rows(ev, proto))]
    if ev.tests:
        parts += ["", "## Paired one-tailed t-tests", "", md_table(TTEST_HEADER, ttest_rows(ev))]
    return "\n".join(parts) + "\n"


def _protocol_json(s: ProtocolSummary) -> dict:
    return {
        "accuracy_mean": s.accuracy_mean, "accuracy_se": s.accuracy_se,
        "time_mean": s.time_mean, "time_se": s.time_se,
        "attempts_mean": s.attempts_mean, "attempts_se": s.attempts_se,
        "forced_share": s.forced_share,
        "per_participant": [
            {"participant_id": p.participant_id, "accuracy": p.accuracy, "time": p.time, "attempts": p.attempts,
             "n_requests": p.n_requests, "forced": p.forced, "decisions": p.decisions}
            for p in s.per_participant
        ],
    }


def to_json(ev: Evaluation) -> dict:
    """The JSON document (NaN written as null)."""
    doc = {
        "dataset": ev.dataset,
        "threshold": ev.threshold,
        "models": {m: {proto: _protocol_json(ev.summaries[m][proto]) for proto in PROTOCOLS} for m in ev.models},
        "tests": [
            {"a": t.a, "b": t.b, "protocol": t.protocol, "metric": t.metric, "alternative": t.alternative,
             "n": t.n, "mean_diff": t.mean_diff, "statistic": t.statistic, "df": t.df, "p": t.p, "note": t.note}
            for t in ev.tests
        ],
        **ev.extra,
    }
    return nan_to_none(doc)


def json_text(ev: Evaluation) -> str:
    return json.dumps(to_json(ev), indent=2, allow_nan=False) + "\n"
