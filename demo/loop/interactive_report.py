"""What ``mrfetch interact`` reports: per model the means over people of each
person's request means, their paired one-tailed t-tests (as ``mrfetch evaluate``
writes them), Markdown, and the threshold sweep (docs/interactive.md).

Per person (``per_participant``): success_rate = share of requests handed over;
gave_up_share = share the person gave up on; attempts = previews per request,
wrong_attempts the wrong ones; time_to_handover = mean over the handed-over
requests of the time from speech onset to the end of the handover motion (s);
decision_time_first = mean time of the first commit from speech onset (clipped
at 0; requests with a commit); robot_motion_s = planning + preview motion of
every guess + the handover's execution, per request; wrong_motion_s and
wrong_ee_path_m the same on wrong guesses only (s, m).  A model's figure is the
mean of its people's (``time_to_handover_se`` the standard error across people).
``answers``: how the robot read the people's answers (:func:`answer_summary`);
``per_request``: every request's record (RequestOutcome.record).
"""
from __future__ import annotations

import json
import math

import numpy as np

from fusion.evaluation.metrics import TEST_PAIRS, mean_se, paired_test
from fusion.evaluation.report import MODEL_NAMES, is_finite, md_table, nan_to_none, p_text, plus_minus, text_table

PROTOCOL = "interactive"
# The hypotheses of the t-tests: b improves on a (as fusion.evaluation.metrics.ALTERNATIVES).
TEST_METRICS = {"time_to_handover": "less", "success": "greater"}
_PER_PERSON_KEY = {"time_to_handover": "time_to_handover", "success": "success_rate"}


def _mean(values) -> float:
    v = np.asarray([x for x in values if x is not None], dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else math.nan


def person_metrics(participant_id: str, outcomes) -> dict:
    """One person's means over their requests of one model (RequestOutcome list)."""
    n = len(outcomes)
    motion = [o.motion() for o in outcomes]
    return {
        "participant_id": participant_id,
        "n_requests": n,
        "success_rate": sum(o.handed_over for o in outcomes) / n if n else math.nan,
        "gave_up_share": sum(o.outcome == "gave_up" for o in outcomes) / n if n else math.nan,
        "attempts": _mean(len(o.previews) for o in outcomes),
        "wrong_attempts": _mean(o.n_wrong for o in outcomes),
        "time_to_handover": _mean(o.time_to_handover_s for o in outcomes),
        "decision_time_first": _mean(o.decision_time_first_s for o in outcomes),
        **{k: _mean(m[k] for m in motion) for k in ("robot_motion_s", "wrong_motion_s", "wrong_ee_path_m")},
        "forced": sum(not p.voluntary for o in outcomes for p in o.previews),
        "previews": sum(len(o.previews) for o in outcomes),
        "answers": answer_counts(p for o in outcomes for p in o.previews),
    }


ANSWER_COUNTS = ("heard_yes", "heard_no", "no_answer", "misread", "missed_yes", "late_noted")


def answer_counts(previews) -> dict:
    """How the robot read the answers to its previews, scored against the target:
    ``heard_yes``/``heard_no``/``no_answer``; ``misread``: a yes heard to a wrong
    preview or a no to a right one; ``missed_yes``: a right preview with no answer
    heard; ``late_noted``: previews whose answer had not come by the grace period's
    end (the robot noted it and waited)."""
    c = dict.fromkeys(ANSWER_COUNTS, 0)
    for p in previews:
        c["heard_yes"] += p.heard == "yes"
        c["heard_no"] += p.heard == "no"
        c["no_answer"] += not p.heard
        c["misread"] += (p.heard == "yes" and not p.correct) or (p.heard == "no" and p.correct)
        c["missed_yes"] += p.correct and not p.heard
        c["late_noted"] += not math.isnan(p.no_answer_t)
    return c


def answer_summary(counts: list[dict]) -> dict:
    """The answer counts summed over people, with ``misread_rate`` (misread among the
    answers heard) and ``unheard_rate`` (previews with no answer heard)."""
    tot = {k: int(sum(c[k] for c in counts)) for k in ANSWER_COUNTS}
    heard = tot["heard_yes"] + tot["heard_no"]
    shown = heard + tot["no_answer"]
    return {**tot, "previews": shown, "misread_rate": tot["misread"] / heard if heard else math.nan,
            "unheard_rate": tot["no_answer"] / shown if shown else math.nan}


def model_summary(per_person: list[dict]) -> dict:
    """A model's figures: means over people (the JSON's ``models[MODEL]``)."""
    col = lambda k: [p[k] for p in per_person]
    tth, tth_se = mean_se(col("time_to_handover"))
    previews = sum(col("previews"))
    return {
        "success_rate": mean_se(col("success_rate"))[0],
        "attempts_mean": mean_se(col("attempts"))[0],
        "wrong_attempts_mean": mean_se(col("wrong_attempts"))[0],
        "time_to_handover_mean": tth,
        "time_to_handover_se": tth_se,
        "decision_time_first_mean": mean_se(col("decision_time_first"))[0],
        "robot_motion_s_mean": mean_se(col("robot_motion_s"))[0],
        "wrong_motion_s_mean": mean_se(col("wrong_motion_s"))[0],
        "wrong_ee_path_m_mean": mean_se(col("wrong_ee_path_m"))[0],
        "gave_up_share": mean_se(col("gave_up_share"))[0],
        "success_rate_se": mean_se(col("success_rate"))[1],
        "forced_share": sum(col("forced")) / previews if previews else math.nan,
        "answers": answer_summary(col("answers")),
        "per_participant": per_person,
    }


def per_model(runs, models) -> dict[str, list[dict]]:
    """{model: [person metrics, in person order]} of interactive_session.PersonRun's."""
    return {m: [person_metrics(r.participant_id, r.results[m]) for r in runs] for m in models}


def paired(a_people: list[dict], b_people: list[dict], metric: str, a: str, b: str,
           alternative: str | None = None) -> dict:
    """The paired one-tailed t-test of b against a on one per-person metric, as
    ``mrfetch evaluate`` writes its tests (scipy.stats.ttest_rel via
    fusion.evaluation.metrics.paired_test)."""
    if [p["participant_id"] for p in a_people] != [p["participant_id"] for p in b_people]:
        raise ValueError(f"{a!r} and {b!r} were run on different people")
    key = _PER_PERSON_KEY[metric]
    alt = alternative or TEST_METRICS[metric]
    t, df, p, n, md, note = paired_test([x[key] for x in a_people], [x[key] for x in b_people], alt)
    return {"a": a, "b": b, "protocol": PROTOCOL, "metric": metric, "alternative": alt, "n": n, "mean_diff": md,
            "statistic": t, "df": df, "p": p, "note": note}


def model_tests(people: dict[str, list[dict]]) -> list[dict]:
    """BF+TP vs BF and BF+TP+OA vs BF+TP (those run), on time to handover and success."""
    return [paired(people[a], people[b], metric, a, b)
            for a, b in TEST_PAIRS if a in people and b in people for metric in TEST_METRICS]


def report(runs, models, *, seed: int, policy: dict, threshold: float, extra: dict | None = None) -> dict:
    """The JSON document of ``mrfetch interact`` (NaN as null)."""
    people = per_model(runs, models)
    doc = {
        "models": {m: {**model_summary(people[m]), "per_request": [o.record() for r in runs for o in r.results[m]]}
                   for m in models},
        "tests": model_tests(people),
        "participants": len(runs),
        "requests": len(next(iter(runs[0].results.values()))) if runs else 0,
        "seed": seed,
        "policy": policy["policy"],
        "threshold": threshold,
        "policy_settings": policy,
        **(extra or {}),
    }
    return nan_to_none(doc)


def json_text(doc: dict) -> str:
    """JSON with NaN written as null (as mrfetch evaluate)."""
    return json.dumps(nan_to_none(doc), indent=2, allow_nan=False) + "\n"


# ----------------------------------------------------------------------------- tables

HEADER = ("Model", "Success", "Time to handover (s)", "First decision (s)", "Attempts", "Wrong", "Gave up",
          "Robot motion (s)", "Wrong motion (s)", "Wrong ee path (m)", "Forced", "Misread answers", "Unheard")


def _num(x, fmt: str, unit: str = "") -> str:
    return f"{x:{fmt}}{unit}" if is_finite(x) else "-"


def table_rows(doc: dict) -> list[tuple[str, ...]]:
    rows = []
    for m, s in doc["models"].items():
        rows.append((MODEL_NAMES.get(m, m), _num(100 * s["success_rate"] if is_finite(s["success_rate"]) else None,
                                                  ".1f", "%"),
                     plus_minus(s["time_to_handover_mean"], s["time_to_handover_se"], ".2f"),
                     _num(s["decision_time_first_mean"], ".2f"), _num(s["attempts_mean"], ".2f"),
                     _num(s["wrong_attempts_mean"], ".2f"),
                     _num(100 * s["gave_up_share"] if is_finite(s["gave_up_share"]) else None, ".1f", "%"),
                     _num(s["robot_motion_s_mean"], ".2f"), _num(s["wrong_motion_s_mean"], ".2f"),
                     _num(s["wrong_ee_path_m_mean"], ".3f"),
                     _num(100 * s["forced_share"] if is_finite(s["forced_share"]) else None, ".1f", "%"),
                     *_answer_cells(s.get("answers"))))
    return rows


def _answer_cells(a: dict | None) -> tuple[str, str]:
    if not a:
        return "-", "-"
    heard = a["heard_yes"] + a["heard_no"]
    return (f"{a['misread']}/{heard}", f"{a['no_answer']}/{a['previews']}")


TEST_HEADER = ("Metric", "H1 (one-tailed)", "n", "mean diff", "t", "df", "p", "Note")


def test_rows(tests: list[dict]) -> list[tuple[str, ...]]:
    out = []
    for t in tests:
        hyp = f"{MODEL_NAMES.get(t['b'], t['b'])} {'>' if t['alternative'] == 'greater' else '<'} " \
              f"{MODEL_NAMES.get(t['a'], t['a'])}"
        out.append((t["metric"], hyp, str(t["n"]), _num(t["mean_diff"], ".3f"), _num(t["statistic"], ".3f"),
                    str(t["df"]), p_text(t["p"]), t.get("note", "")))
    return out


def intro(doc: dict) -> str:
    pol = doc["policy_settings"]
    how = f"threshold {doc['threshold']:g}" if doc["policy"] == "threshold" else "cost-aware commit"
    return (f"{doc['participants']} people x {doc['requests']} requests, seed {doc['seed']}, {how} "
            f"(forced after {pol.get('forced_after_s', '-')} s of silence); means over people; time to handover "
            "from speech onset to the end of the handover, handed-over requests")


def text_report(doc: dict) -> str:
    parts = [intro(doc), "", text_table(HEADER, table_rows(doc))]
    if doc["tests"]:
        parts += ["", "Paired one-tailed t-tests (scipy.stats.ttest_rel) on per-person values",
                  text_table(TEST_HEADER, test_rows(doc["tests"]))]
    return "\n".join(parts) + "\n"


def markdown_report(doc: dict) -> str:
    parts = ["# Interaction", "", intro(doc) + ".", "", md_table(HEADER, table_rows(doc))]
    if doc["tests"]:
        parts += ["", "## Paired one-tailed t-tests", "", md_table(TEST_HEADER, test_rows(doc["tests"]))]
    comp = doc.get("policy_comparison")
    if comp:
        tests = [t for c in comp.values() for t in c.get("tests", [])]
        parts += ["", "## The cost-aware commit against the best fixed threshold", "",
                  md_table(COMPARISON_HEADER, comparison_rows(comp)), "", md_table(TEST_HEADER, test_rows(tests))]
    return "\n".join(parts) + "\n"


COMPARISON_HEADER = ("Model", "Policy", "Success", "Time to handover (s)", "First decision (s)", "Attempts")


def comparison_rows(comp: dict) -> list[tuple[str, ...]]:
    rows = []
    for m, c in comp.items():
        if c.get("best_threshold") is None:
            continue
        for label, s in ((f"threshold {c['best_threshold']:g} (best of the sweep)", c["threshold"]),
                         ("cost-aware", c["cost"])):
            rows.append((MODEL_NAMES.get(m, m), label,
                         _num(100 * s["success_rate"] if is_finite(s["success_rate"]) else None, ".1f", "%"),
                         plus_minus(s["time_to_handover_mean"], s["time_to_handover_se"], ".2f"),
                         _num(s["decision_time_first_mean"], ".2f"), _num(s["attempts_mean"], ".2f")))
    return rows


def comparison_text(comp: dict) -> str:
    tests = [t for c in comp.values() for t in c.get("tests", [])]
    return ("\nThe cost-aware commit against the best fixed threshold of the sweep (same people)\n"
            + text_table(COMPARISON_HEADER, comparison_rows(comp)) + "\n\n"
            + text_table(TEST_HEADER, test_rows(tests)) + "\n")
