"""Per-participant metrics, mean +- SE across participants, forced share and the
paired one-tailed t-tests of the paper's Tables 1 and 2 (docs/evaluation.md).

Everything here works on :class:`fusion.filter.replay.ReplayResult`-like objects (only
the per-request arrays and the attempt log are read) and needs no dataset.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

PROTOCOLS: tuple[str, ...] = ("first", "multiple")
METRICS: tuple[str, ...] = ("accuracy", "time")

# The hypotheses, as data: b improves on a.  Accuracy: b > a ("greater"); time:
# b < a ("less").  scipy's ttest_rel(b, a, alternative=...) tests mean(b - a).  The
# paper's two pairs, then the chosen adaptation (BF+TP+OA*) against BF+TP and
# against the paper's OA.
TEST_PAIRS: tuple[tuple[str, str], ...] = (("bf", "bf+tp"), ("bf+tp", "bf+tp+oa"), ("bf+tp", "bf+tp+oa*"),
                                           ("bf+tp+oa", "bf+tp+oa*"), ("bf+tp", "bf+tp+sl"))
ALTERNATIVES: dict[str, str] = {"accuracy": "greater", "time": "less"}


@dataclass(frozen=True)
class ParticipantMetrics:
    """One participant under one protocol.

    accuracy: % of their requests correct; time: mean decision time over their
    requests (s from speech onset; requests without any decision are left out,
    NaN if none has one); attempts: mean attempts per request; forced /
    decisions: forced decisions and all decisions counted for the forced share.
    """

    participant_id: str
    n_requests: int
    accuracy: float
    time: float
    attempts: float
    forced: int
    decisions: int

    @property
    def forced_share(self) -> float:
        return self.forced / self.decisions if self.decisions else math.nan


def _nanmean(v: np.ndarray) -> float:
    v = np.asarray(v, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else math.nan


def participant_metrics(result, protocol: str, participant_id: str = "") -> ParticipantMetrics:
    """Metrics of one participant's replay (a ReplayResult) under ``protocol``.

    first: a request is correct when its first decision is; time = first_time;
    attempts = 1 for every request with a decision; forced = first decisions not
    voluntary.  multiple: correct when any attempt is (the final forced guess
    included); time = multi_time; attempts = n_attempts; forced = every forced
    attempt, out of all attempts.
    """
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {protocol!r}; choose from {', '.join(PROTOCOLS)}")
    n_att = np.asarray(result.n_attempts)
    n = len(n_att)
    decided = n_att > 0
    if protocol == "first":
        correct = np.asarray(result.first_correct, dtype=bool)
        time = _nanmean(np.asarray(result.first_time)[decided])
        attempts = float(decided.mean()) if n else math.nan
        forced = int((~np.asarray(result.first_voluntary, dtype=bool))[decided].sum())
        decisions = int(decided.sum())
    else:
        correct = np.asarray(result.multi_correct, dtype=bool)
        time = _nanmean(np.asarray(result.multi_time)[decided])
        attempts = float(n_att.mean()) if n else math.nan
        vol = np.asarray(result.attempts["voluntary"], dtype=bool)
        forced = int((~vol).sum())
        decisions = int(vol.size)
    accuracy = 100.0 * float(correct.mean()) if n else math.nan
    return ParticipantMetrics(participant_id, n, accuracy, time, attempts, forced, decisions)


def mean_se(values) -> tuple[float, float]:
    """Mean and standard error (scipy.stats.sem: sd(ddof=1)/sqrt(n)) of the finite
    values (SE is NaN for fewer than two)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not v.size:
        return math.nan, math.nan
    se = float(stats.sem(v)) if v.size > 1 else math.nan
    return float(v.mean()), se


@dataclass
class ProtocolSummary:
    """One model under one protocol, across participants."""

    per_participant: list[ParticipantMetrics]
    accuracy_mean: float = field(init=False)
    accuracy_se: float = field(init=False)
    time_mean: float = field(init=False)
    time_se: float = field(init=False)
    attempts_mean: float = field(init=False)
    attempts_se: float = field(init=False)
    forced_share: float = field(init=False)

    def __post_init__(self):
        pp = self.per_participant
        self.accuracy_mean, self.accuracy_se = mean_se([p.accuracy for p in pp])
        self.time_mean, self.time_se = mean_se([p.time for p in pp])
        self.attempts_mean, self.attempts_se = mean_se([p.attempts for p in pp])
        # Pooled over everyone's decisions (not a mean of per-participant shares).
        total = sum(p.decisions for p in pp)
        self.forced_share = sum(p.forced for p in pp) / total if total else math.nan

    def values(self, metric: str) -> np.ndarray:
        return np.array([getattr(p, metric) for p in self.per_participant], dtype=float)

    @property
    def participants(self) -> list[str]:
        return [p.participant_id for p in self.per_participant]


def summarise(results: dict[str, object], protocol: str) -> ProtocolSummary:
    """``results``: participant id -> that participant's ReplayResult (one model)."""
    return ProtocolSummary([participant_metrics(r, protocol, pid) for pid, r in results.items()])


@dataclass(frozen=True)
class PairedTest:
    """A paired one-tailed t-test of b against a on per-participant values.

    statistic = mean(d) / (sd(d) / sqrt(n)) with d = b - a, df = n - 1; p is
    one-tailed in the direction ``alternative`` ("greater": b > a, "less": b < a).
    p (and statistic) are NaN when fewer than two participants have both values
    or the differences have zero variance; ``note`` says which.
    """

    a: str
    b: str
    protocol: str
    metric: str
    alternative: str
    n: int
    mean_diff: float
    statistic: float
    df: int
    p: float
    note: str = ""


def paired_test(a_values, b_values, alternative: str) -> tuple[float, int, float, int, float, str]:
    """(statistic, df, p, n, mean difference, note) of scipy.stats.ttest_rel(b, a).

    Pairs where either value is not finite are dropped (a participant without a
    decision has no time)."""
    if alternative not in ("greater", "less", "two-sided"):
        raise ValueError(f"alternative must be 'greater', 'less' or 'two-sided', got {alternative!r}")
    a = np.asarray(a_values, dtype=float)
    b = np.asarray(b_values, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"paired test needs values of the same participants, got {a.shape} and {b.shape}")
    keep = np.isfinite(a) & np.isfinite(b)
    a, b = a[keep], b[keep]
    n = int(a.size)
    d = b - a
    mean_diff = float(d.mean()) if n else math.nan
    if n < 2:
        return math.nan, max(n - 1, 0), math.nan, n, mean_diff, f"fewer than 2 participants (n={n})"
    if np.all(d == d[0]):
        # scipy would divide by zero; no spread of the differences, no test.
        return math.nan, n - 1, math.nan, n, mean_diff, "zero variance of the differences"
    res = stats.ttest_rel(b, a, alternative=alternative)
    return float(res.statistic), int(res.df), float(res.pvalue), n, mean_diff, ""


def paired_tests(summaries: dict[str, dict[str, ProtocolSummary]]) -> list[PairedTest]:
    """The paper's tests for every pair of TEST_PAIRS whose models were evaluated:
    ``summaries[model][protocol]``."""
    out = []
    for a, b in TEST_PAIRS:
        if a not in summaries or b not in summaries:
            continue
        for protocol in PROTOCOLS:
            sa, sb = summaries[a][protocol], summaries[b][protocol]
            if sa.participants != sb.participants:
                raise ValueError(f"models {a!r} and {b!r} were evaluated on different participants")
            for metric in METRICS:
                alt = ALTERNATIVES[metric]
                t, df, p, n, md, note = paired_test(sa.values(metric), sb.values(metric), alt)
                out.append(PairedTest(a, b, protocol, metric, alt, n, md, t, df, p, note))
    return out


@dataclass
class Evaluation:
    """Everything one evaluation reports: per model and protocol the summary, and
    the paired tests."""

    dataset: str
    threshold: float
    models: tuple[str, ...]
    summaries: dict[str, dict[str, ProtocolSummary]]
    tests: list[PairedTest]
    extra: dict = field(default_factory=dict)


def evaluate_results(per_participant: dict[str, dict[str, object]], dataset: str, threshold: float,
                     models=None, extra: dict | None = None) -> Evaluation:
    """``per_participant``: participant id -> {model: ReplayResult} (one threshold)."""
    if not per_participant:
        raise ValueError("no participants to evaluate")
    if models is None:
        models = tuple(next(iter(per_participant.values())))
    summaries = {
        m: {proto: summarise({pid: res[m] for pid, res in per_participant.items()}, proto) for proto in PROTOCOLS}
        for m in models
    }
    return Evaluation(dataset, float(threshold), tuple(models), summaries, paired_tests(summaries), dict(extra or {}))
