"""A cost-aware commit (``mrfetch interact --policy cost``; docs/interactive.md section 5,
where the rule and how it is learned are derived).

At every row the robot weighs committing now to the top candidate, of belief p,
against waiting::

    commit when (1 - q(p)) * loss <= W(state),   loss = max(busy, L_answer) + C

``q`` is the calibrated probability that the top candidate is the target, ``busy`` the
candidate's planning and preview, ``L_answer`` the time until the answer is heard, ``C``
the expected time from a rejection to a right commit and ``W`` the value of listening on
in the request's state (first round or clarification, silent or not).  Everything is
learned from the training recordings only (:func:`fit_cost_policies_out_of_sample`: the
people served are never among them), and cached on disk like the models.
"""
from __future__ import annotations

import os
from dataclasses import asdict, dataclass

import numpy as np
from joblib import Parallel, delayed
from sklearn.isotonic import IsotonicRegression
from threadpoolctl import threadpool_limits

import fusion
from demo.cache import dataset_key, entry, read_json, write_json
from demo.loop.commit_policy import SilenceClock
from demo.loop.answer import AnswerListener
from fusion.config import FilterConfig
from fusion.filter.calibration import CalibrationConfig
from fusion.filter.prepare import prepare_participant
from fusion.filter.replay import replay
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary
from fusion.temporal.features import timing_features
from fusion.temporal.tp_model import TPModel

SILENT_S = 1.0  # a row is "silent" when the person has made no sound for this long
Q_GRID = 41  # q(p) is kept on this many beliefs 0..1 (linear between them)
THETAS = np.round(np.arange(0.02, 1.0, 0.02), 2)  # the rules tried on the recordings: commit when q >= theta
NO_DECISION = 2.0  # a replay threshold no belief reaches: beliefs without decisions
PHASES = ("first", "clarification")


@dataclass(frozen=True)
class CostModel:
    """What the cost-aware commit learned: the calibration curve ``q(p)`` on a grid,
    ``wait_s[phase][silent]`` (W), the thresholds behind them, and the latencies."""

    q_x: tuple[float, ...]
    q_y: tuple[float, ...]
    wait_s: tuple[tuple[float, float], tuple[float, float]]  # [first, clarification][talking, silent]
    theta: tuple[tuple[float, float], tuple[float, float]]
    answer_s: float  # L_answer
    clarify_s: float  # C
    first_s: float  # the first round's expected time to a right commit under the learned rule
    n_rows: int
    n_wrong_guesses: int

    def q(self, p: float) -> float:
        return float(np.interp(p, self.q_x, self.q_y))


class CostPolicy:
    """Commit to the top candidate when ``(1 - q(p)) * loss <= W(state)`` (module docstring)."""

    name = "cost"
    needs_cost = True

    def __init__(self, model: CostModel):
        self.model = model

    def loss(self, busy_s: float) -> float:
        m = self.model
        return max(busy_s, m.answer_s) + m.clarify_s

    def commit(self, top: int, belief: float, silent_s: float, busy_s: float, rejected: int = 0) -> bool:
        m = self.model
        wait = m.wait_s[int(rejected > 0)][int(silent_s >= SILENT_S)]
        return (1.0 - m.q(belief)) * self.loss(busy_s) <= wait

    def describe(self) -> dict:
        m = self.model
        return {"policy": self.name, "silent_s": SILENT_S, "answer_s": m.answer_s, "clarify_s": m.clarify_s,
                "first_round_s": m.first_s,
                "wait_s": {ph: {"talking": m.wait_s[i][0], "silent": m.wait_s[i][1]} for i, ph in enumerate(PHASES)},
                "theta": {ph: {"talking": m.theta[i][0], "silent": m.theta[i][1]} for i, ph in enumerate(PHASES)},
                "q": {"belief": list(m.q_x), "q": list(m.q_y)}, "n_rows": m.n_rows,
                "n_wrong_guesses": m.n_wrong_guesses}


# ----------------------------------------------------------------------------- learning it

def _rows_of(tab) -> list[dict]:
    return [tab.row(i) for i in range(len(tab))]


def request_traces(dataset, part, batch, beliefs, vocabulary: Vocabulary = DEFAULT_VOCABULARY,
                   skeleton: list[dict] | None = None) -> list[dict]:
    """Per recorded request of one participant: t, beliefs (rows, N), target slot,
    the silence before each row, the wizard's guesses (row, slot) and when the
    person's answer to each was heard (``skeleton``: :func:`request_skeleton`'s, where
    already at hand: it does not depend on the model)."""
    skeleton = request_skeleton(dataset, part, vocabulary) if skeleton is None else skeleton
    out = []
    for r, sk in enumerate(skeleton):
        a, b = batch.offsets[r], batch.offsets[r + 1]
        out.append({"t": batch.t[a:b], "beliefs": beliefs[a:b], "target": int(batch.target[r]),
                    "silent": sk["silent"], "guesses": sk["guesses"], "onset": float(batch.onset[r])})
    return out


def request_skeleton(dataset, part, vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> list[dict]:
    """Per recorded request of one participant, what no model changes: the silence
    before each row and the wizard's guesses [row, slot, row where the answer was
    heard (None: never)], the answer heard as the live loop hears it."""
    out = []
    ks = dataset.requests.of_participant(part.participant_id)
    ids = list(part.object_ids)
    for k in ks:
        rows = _rows_of(dataset.request_rows(int(k)))
        clock = SilenceClock(None)
        silent = np.empty(len(rows))
        guesses = []
        prev = ""
        for i, row in enumerate(rows):
            clock.observe(float(row["t"]), row)
            silent[i] = clock.silent_s(float(row["t"]))
            g = row["wizard_guess_id"]
            if g and g != prev:
                guesses.append([i, ids.index(g), None])
            prev = g
        for g in guesses:  # when the answer to each guess was heard
            i0 = g[0]
            listen = AnswerListener(float(rows[i0]["t"]), rows[i0 - 1]["speech_text"] if i0 else "",
                                    bool(i0) and rows[i0 - 1]["speaking"] == 1, vocabulary=vocabulary)
            for i in range(i0, len(rows)):
                if listen.observe(float(rows[i]["t"]), rows[i]):
                    g[2] = i
                    break
        out.append({"silent": silent, "guesses": guesses})
    return out


@dataclass
class Segments:
    """Rows a decision could be taken at, grouped in segments (a first round or a
    clarification): per row the top belief, whether it is the target, whether
    the person is silent, its time; per segment its start, its end (the forced
    guess) and whether that forced guess would be right."""

    p: np.ndarray
    right: np.ndarray
    silent: np.ndarray
    t: np.ndarray
    seg: np.ndarray  # segment of each row
    start: np.ndarray
    end: np.ndarray
    end_right: np.ndarray

    def cost(self, theta_talk: float, theta_silent: float, q: np.ndarray) -> tuple[float, float]:
        """(A, B) of the rule commit when q >= theta: the mean time to the commit (or
        the segment's forced guess) and the share of wrong ones."""
        hit = q >= np.where(self.silent, theta_silent, theta_talk)
        n = len(self.start)
        first = np.full(n, len(hit))
        idx = np.flatnonzero(hit)
        np.minimum.at(first, self.seg[idx], idx)
        got = first < len(hit)
        f = np.where(got, first, 0)
        when = np.where(got, self.t[f], self.end)
        wrong = np.where(got, ~self.right[f], ~self.end_right)
        return float(np.mean(when - self.start)), float(np.mean(wrong))


def _segments(parts: list[tuple]) -> Segments:
    if not parts:
        return Segments(*(np.zeros(0) for _ in range(4)), np.zeros(0, np.int64), np.zeros(0), np.zeros(0),
                        np.zeros(0, bool))
    cols = list(zip(*parts))
    rows = [np.concatenate(c) for c in cols[:4]]
    seg = np.concatenate([np.full(len(c), k) for k, c in enumerate(cols[0])])
    return Segments(rows[0], rows[1].astype(bool), rows[2].astype(bool), rows[3], seg, np.asarray(cols[4], float),
                    np.asarray(cols[5], float), np.asarray(cols[6], bool))


def segments_of(traces: list[dict]) -> tuple[Segments, Segments, list[float]]:
    """The first rounds and the clarifications of the recorded requests, and the answers' latencies."""
    first, clar, answers = [], [], []
    for tr in traces:
        t, bel, target, g = tr["t"], tr["beliefs"], tr["target"], tr["guesses"]
        n = len(t)

        def piece(a: int, b: int, belief: np.ndarray, t0: float):
            if b <= a:
                return None
            top = belief[a:b].argmax(axis=1)
            end = t[b] if b < n else t[n - 1]
            return (belief[a:b].max(axis=1), top == target, tr["silent"][a:b] >= SILENT_S, t[a:b], t0, end,
                    belief[b - 1].argmax() == target)

        phase_end = g[0][0] if g else n
        pc = piece(int(np.searchsorted(t, tr["onset"], side="left")), phase_end, bel, tr["onset"])
        if pc is not None:
            first.append(pc)
        active = np.ones(bel.shape[1], bool)
        for j, (row, slot, heard) in enumerate(g):
            if slot == target:
                break
            active[slot] = False
            if heard is None:
                continue
            answers.append(t[heard] - t[row])
            nxt = g[j + 1][0] if j + 1 < len(g) else n
            kept = np.where(active, bel, 0.0)
            kept = kept / np.maximum(kept.sum(axis=1, keepdims=True), 1e-300)
            pc = piece(heard, nxt, kept, t[heard])
            if pc is not None:
                clar.append(pc)
    return _segments(first), _segments(clar), answers


def _best_rule(segs: Segments, q: np.ndarray, objective) -> tuple[float, float, float]:
    """(theta_talking, theta_silent, value) minimising ``objective(A, B)`` over THETAS."""
    best = (1.0, 1.0, np.inf)
    for a in THETAS:
        for b in THETAS:
            v = objective(*segs.cost(a, b, q))
            if v < best[2]:
                best = (float(a), float(b), float(v))
    return best


def learn_cost_model(traces: list[dict]) -> CostModel:
    """The CostModel of the recorded requests' traces (:func:`request_traces`)."""
    first, clar, answers = segments_of(traces)
    if not len(first.p):
        raise ValueError("no recorded rows to learn the cost-aware commit from")
    p = np.concatenate([first.p, clar.p])
    iso = IsotonicRegression(y_min=0.0, y_max=1.0, increasing=True, out_of_bounds="clip")
    iso.fit(p, np.concatenate([first.right, clar.right]).astype(float))
    L = float(np.median(answers)) if answers else 0.0
    grid = np.linspace(0.0, 1.0, Q_GRID)
    q_grid = iso.predict(grid)  # the curve the live rule reads (linear between grid points), learned on as is
    q_first, q_clar = np.interp(first.p, grid, q_grid), np.interp(clar.p, grid, q_grid)
    if len(clar.p):
        ct, cs, C = _best_rule(clar, q_clar, lambda A, B: (A + B * L) / (1.0 - B) if B < 1.0 else np.inf)
    else:  # no wrong guess recorded: a wrong guess costs its answer only
        ct, cs, C = 0.5, 0.5, 0.0
    ft, fs, F = _best_rule(first, q_first, lambda A, B: A + B * (L + C))
    loss = L + C
    wait = tuple(tuple((1.0 - th) * loss for th in pair) for pair in ((ft, fs), (ct, cs)))
    return CostModel(tuple(float(x) for x in grid), tuple(float(y) for y in q_grid), wait,
                     ((ft, fs), (ct, cs)), L, float(C), float(F), len(p), len(answers))


def training_traces(dataset, fitted, model: str, parts, config: FilterConfig = FilterConfig(),
                    vocabulary: Vocabulary = DEFAULT_VOCABULARY, skeletons: dict | None = None) -> list[dict]:
    """Every training request's trace under ``model`` (beliefs of the fitted filter,
    no decisions); ``parts`` the dataset's prepared participants (prepare_participant);
    ``skeletons``: {participant_id: request_skeleton} where already at hand."""
    out = []
    for part in parts:
        if isinstance(fitted, TPModel):
            batch = fitted.bf_.batch([part])
            if model != "bf":
                feat = timing_features(part, config.tp_window_s, config.tp_after_s)
                batch = batch.with_disc(fitted.evidence_of(model, part, feat))
        else:
            batch = fitted.batch([part])
        _, beliefs = replay(batch, NO_DECISION, record_beliefs=True)
        out += request_traces(dataset, part, batch, beliefs, vocabulary,
                              (skeletons or {}).get(part.participant_id))
    return out


def fit_cost_policies(dataset, fitted: dict, config: FilterConfig = FilterConfig(),
                      calibration_config: CalibrationConfig = CalibrationConfig(), cache: bool = True,
                      vocabulary: Vocabulary = DEFAULT_VOCABULARY, exclude: str | None = None,
                      parts=None, skeletons: dict | None = None) -> dict:
    """{model: CostPolicy} learned on the participants of ``dataset`` but ``exclude``
    (the models' training data) with the fitted models ``fitted`` ({model: fitted}, as
    interactive_session.fit_interactive, with ``vocabulary``); ``parts``: the dataset's
    prepared participants and ``skeletons`` their request_skeleton's, where already at hand."""
    out = {}
    for model, fit in fitted.items():
        path = _path(dataset, model, fit, config, calibration_config, vocabulary, exclude, cache)
        cm = _read(path)
        if cm is None:
            if parts is None:  # calibrated once for all models
                parts = [prepare_participant(dataset, pid, calibration_config, vocabulary=vocabulary)
                         for pid in dataset.participants]
            train = [p for p in parts if p.participant_id != exclude]
            cm = learn_cost_model(training_traces(dataset, fit, model, train, config, vocabulary, skeletons))
            _write(path, cm)
        out[model] = CostPolicy(cm)
    return out


def fit_cost_policies_out_of_sample(dataset, served, config: FilterConfig = FilterConfig(),
                                    calibration_config: CalibrationConfig = CalibrationConfig(), cache: bool = True,
                                    vocabulary: Vocabulary = DEFAULT_VOCABULARY, jobs: int = 1) -> dict:
    """{pid: {model: CostPolicy}} for the people of ``served`` (an
    interactive_session.Served): each learned with that person's fold on the same
    training participants (never on a recording of them); ``jobs`` folds in parallel."""
    members = set(dataset.participants)
    folds = list(dict.fromkeys(p if p in members else None for p in served.ids))
    fold_fit = {pid: served.fitted[pid if pid is not None else next(q for q in served.ids if q not in members)]
                for pid in folds}
    parts, skeletons = None, None
    need = [pid for pid in folds if any(_read(_path(dataset, m, f, config, calibration_config, vocabulary, pid,
                                                      cache)) is None for m, f in fold_fit[pid].items())]
    if need:
        parts = [prepare_participant(dataset, pid, calibration_config, vocabulary=vocabulary)
                 for pid in dataset.participants]
        skeletons = {p.participant_id: request_skeleton(dataset, p, vocabulary) for p in parts}  # shared by folds
    n = 1 if jobs == 1 or len(folds) < 2 else min(len(folds), jobs if jobs > 0 else (os.cpu_count() or 1))
    chunks = [folds[i::n] for i in range(n)]
    work = [delayed(_fold_policies)(dataset, {pid: fold_fit[pid] for pid in c}, config, calibration_config, cache,
                                    vocabulary, parts, skeletons) for c in chunks]
    done = [f(*a, **kw) for f, a, kw in work] if n == 1 else Parallel(n_jobs=n, backend="loky")(work)
    by_fold = {pid: pol for d in done for pid, pol in d.items()}
    return {pid: by_fold[pid if pid in members else None] for pid in served.ids}


def _fold_policies(dataset, fits: dict, config, calibration_config, cache, vocabulary, parts, skeletons) -> dict:
    with threadpool_limits(limits=1, user_api="blas"):
        return {pid: fit_cost_policies(dataset, fit, config, calibration_config, cache, vocabulary, exclude=pid,
                                       parts=parts, skeletons=skeletons) for pid, fit in fits.items()}


def _path(dataset, model, fit, config, calibration_config, vocabulary, exclude, cache):
    if not cache:
        return None
    key = dataset_key(dataset, fusion, model=model, silent=SILENT_S, thetas=THETAS.tolist(),
                      config=asdict(config), calibration=asdict(calibration_config), fitted=type(fit).__name__,
                      seed=getattr(fit, "random_state", None), vocabulary=vocabulary.fingerprint(),
                      answers=vocabulary.answers, exclude=exclude, adaptation=str(getattr(fit, "adaptation_", None)))
    return entry("cost-policy", f"{model}-{key}.json") if key else None


def _read(path) -> CostModel | None:
    d = read_json(path)
    if d is None:
        return None
    try:
        tup = lambda x: tuple(tuple(v) for v in x)  # noqa: E731
        return CostModel(tuple(d["q_x"]), tuple(d["q_y"]), tup(d["wait_s"]), tup(d["theta"]), d["answer_s"],
                         d["clarify_s"], d["first_s"], d["n_rows"], d["n_wrong_guesses"])
    except (KeyError, TypeError):  # damaged: learn again (and overwrite it)
        return None


def _write(path, cm: CostModel) -> None:
    write_json(path, asdict(cm))
