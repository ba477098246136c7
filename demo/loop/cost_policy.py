"""A cost-aware commit (``mrfetch interact --policy cost``; docs/interactive.md).

The robot compares, at every row, two ways of reaching a right commit:

- commit now to the top candidate: right with probability q, and then nothing
  more is needed; wrong with 1 - q, and then the robot is blocked until the
  person's answer is heard (the candidate's planning + preview, or the answer's
  latency if longer) and needs the person's clarification before it is sure
  again: ``loss = max(busy, L_answer) + R_clar``;
- wait: the belief will become sure (the target's belief reaches ``SURE``) in
  ``tau`` seconds.

It commits when waiting is expected to take longer than the expected loss of
committing: ``tau(p, silent) >= (1 - q(p)) * loss``.  Every constant is learned
from the training data only (the dataset the models are fitted on), by replaying
its recordings through the fitted filter without decisions:

- ``q(p)``: P(the top candidate is the target | its belief p), an isotonic
  regression over the rows of every request before the recording's first wizard
  guess (the part of a recording the wizard did not shape);
- ``tau(p, silent)``: the mean time, from such a row, until the target's belief
  first reaches ``SURE`` (censored at the first wizard guess), per belief bin and
  whether the person has been silent for ``SILENT_S``;
- ``L_answer``: the median time from a wrong wizard guess to the person's answer
  being heard (the live loop's rule, :class:`demo.loop.interactive.AnswerListener`);
- ``R_clar``: the median time from that answer until the target's belief, with
  the wrong guesses excluded, reaches ``SURE`` (censored at the next guess).

The beliefs are the fitted model's on its own training people (in-sample), so q
is slightly optimistic.  The fit is cached on disk like the models.
"""
from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass

import numpy as np
from sklearn.isotonic import IsotonicRegression

from demo.default_data import cache_dir
from demo.loop.commit_policy import SilenceClock
from demo.loop.interactive import AnswerListener
from demo.loop.session import fitted_key
from fusion.config import FilterConfig
from fusion.filter.calibration import CalibrationConfig
from fusion.filter.prepare import prepare_participant
from fusion.filter.replay import replay
from fusion.temporal.features import timing_features
from fusion.temporal.tp_model import TPModel

SURE = 0.95  # the belief at which the robot is sure (what waiting waits for)
SILENT_S = 1.0  # a row is "silent" when the person has made no sound for this long
P_EDGES = (0.0, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 1.0 + 1e-9)  # belief bins of tau
Q_GRID = 41  # q(p) is kept on this many beliefs 0..1 (linear between them)
NO_DECISION = 2.0  # a replay threshold no belief reaches: beliefs without decisions


@dataclass(frozen=True)
class CostModel:
    """What the cost-aware commit learned: the calibration curve ``q(p)`` as
    isotonic knots, ``tau[silent][bin]`` over ``P_EDGES``, and the latencies."""

    q_x: tuple[float, ...]
    q_y: tuple[float, ...]
    tau: tuple[tuple[float, ...], tuple[float, ...]]  # [talking, silent][belief bin], s
    answer_s: float  # L_answer
    clarify_s: float  # R_clar
    n_rows: int
    n_wrong_guesses: int

    def q(self, p: float) -> float:
        return float(np.interp(p, self.q_x, self.q_y))

    def tau_of(self, p: float, silent: bool) -> float:
        k = min(max(int(np.searchsorted(P_EDGES, p, side="right")) - 1, 0), len(P_EDGES) - 2)
        return self.tau[int(silent)][k]


class CostPolicy:
    """Commit to the top candidate when ``tau(p, silent) >= (1 - q(p)) * loss``
    (module docstring); ``busy_s`` is the candidate's planning + preview."""

    name = "cost"
    needs_cost = True

    def __init__(self, model: CostModel):
        self.model = model

    def expected_loss(self, belief: float, busy_s: float) -> float:
        m = self.model
        return (1.0 - m.q(belief)) * (max(busy_s, m.answer_s) + m.clarify_s)

    def commit(self, top: int, belief: float, silent_s: float, busy_s: float) -> bool:
        wait = self.model.tau_of(belief, silent_s >= SILENT_S)
        return wait >= self.expected_loss(belief, busy_s)

    def describe(self) -> dict:
        m = self.model
        return {"policy": self.name, "sure": SURE, "silent_s": SILENT_S, "answer_s": m.answer_s,
                "clarify_s": m.clarify_s, "belief_bins": list(P_EDGES[:-1]), "tau_talking": list(m.tau[0]),
                "tau_silent": list(m.tau[1]), "q_knots": [list(m.q_x), list(m.q_y)], "n_rows": m.n_rows,
                "n_wrong_guesses": m.n_wrong_guesses}


# ----------------------------------------------------------------------------- learning it

def _rows_of(tab) -> list[dict]:
    return [tab.row(i) for i in range(len(tab))]


def request_traces(dataset, part, batch, beliefs) -> list[dict]:
    """Per recorded request of one participant: t, beliefs (rows, N), target slot,
    the silence before each row, the wizard's guesses (row, slot) and when the
    person's answer to each was heard."""
    out = []
    ks = dataset.requests.of_participant(part.participant_id)
    ids = list(part.object_ids)
    for r, k in enumerate(ks):
        a, b = batch.offsets[r], batch.offsets[r + 1]
        rows = _rows_of(dataset.request_rows(int(k)))
        t = batch.t[a:b]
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
            listen = AnswerListener(float(t[i0]), rows[i0 - 1]["speech_text"] if i0 else "",
                                    bool(i0) and rows[i0 - 1]["speaking"] == 1)
            for i in range(i0, len(rows)):
                if listen.observe(float(rows[i]["t"]), rows[i]):
                    g[2] = i
                    break
        out.append({"t": t, "beliefs": beliefs[a:b], "target": int(batch.target[r]), "silent": silent,
                    "guesses": guesses})
    return out


def _first_sure(belief_target: np.ndarray, t: np.ndarray, start: int, stop: int) -> float:
    """Time from row ``start`` until the target's belief first reaches SURE in rows
    start..stop-1 (censored at row ``stop``'s time, or the last row's)."""
    hit = np.flatnonzero(belief_target[start:stop] >= SURE)
    end = t[start + hit[0]] if hit.size else t[min(stop, len(t) - 1)]
    return float(end - t[start])


def learn_cost_model(traces: list[dict]) -> CostModel:
    """The CostModel of the recorded requests' traces (:func:`request_traces`)."""
    ps, right, taus, silents = [], [], [], []
    answers, clarify = [], []
    for tr in traces:
        t, bel, target, g = tr["t"], tr["beliefs"], tr["target"], tr["guesses"]
        n = len(t)
        phase_end = g[0][0] if g else n  # rows before the first wizard guess
        bt = bel[:, target]
        for i in range(phase_end):
            top = int(np.argmax(bel[i]))
            ps.append(bel[i, top])
            right.append(top == target)
            taus.append(_first_sure(bt, t, i, phase_end))
            silents.append(tr["silent"][i] >= SILENT_S)
        excluded = np.zeros(bel.shape[1], bool)
        for j, (row, slot, heard) in enumerate(g):
            if slot == target:
                break
            excluded[slot] = True
            if heard is None:
                continue
            answers.append(t[heard] - t[row])
            nxt = g[j + 1][0] if j + 1 < len(g) else n
            kept = np.where(excluded, 0.0, bel)
            renorm = kept[:, target] / np.maximum(kept.sum(axis=1), 1e-300)
            if heard < nxt:
                clarify.append(_first_sure(renorm, t, heard, nxt))
    if not ps:
        raise ValueError("no recorded rows to learn the cost-aware commit from")
    p = np.asarray(ps, dtype=float)
    iso = IsotonicRegression(y_min=0.0, y_max=1.0, increasing=True, out_of_bounds="clip").fit(p, np.asarray(right, float))
    tau_arr, sil = np.asarray(taus, float), np.asarray(silents, bool)
    bins = np.clip(np.searchsorted(P_EDGES, p, side="right") - 1, 0, len(P_EDGES) - 2)
    overall = [float(tau_arr[bins == k].mean()) if (bins == k).any() else 0.0 for k in range(len(P_EDGES) - 1)]
    tau = tuple(tuple(float(tau_arr[(bins == k) & (sil == s)].mean()) if ((bins == k) & (sil == s)).sum() >= 5
                      else overall[k] for k in range(len(P_EDGES) - 1)) for s in (False, True))
    grid = np.linspace(0.0, 1.0, Q_GRID)
    return CostModel(tuple(float(x) for x in grid), tuple(float(y) for y in iso.predict(grid)), tau,
                     float(np.median(answers)) if answers else 0.0, float(np.median(clarify)) if clarify else 0.0,
                     len(ps), len(answers))


def training_traces(dataset, fitted, model: str, parts, config: FilterConfig = FilterConfig()) -> list[dict]:
    """Every training request's trace under ``model`` (beliefs of the fitted filter,
    no decisions); ``parts`` the dataset's prepared participants (prepare_participant)."""
    out = []
    for part in parts:
        if isinstance(fitted, TPModel):
            batch = fitted.bf_.batch([part])
            if model != "bf":
                feat = timing_features(part, config.tp_window_s, config.tp_after_s)
                batch = batch.with_disc(fitted.tp_evidence(part, feat, adapt=(model == "bf+tp+oa")))
        else:
            batch = fitted.batch([part])
        _, beliefs = replay(batch, NO_DECISION, record_beliefs=True)
        out += request_traces(dataset, part, batch, beliefs)
    return out


def fit_cost_policies(dataset, fitted: dict, config: FilterConfig = FilterConfig(),
                      calibration_config: CalibrationConfig = CalibrationConfig(), cache: bool = True) -> dict:
    """{model: CostPolicy} learned on ``dataset`` (the models' training data) with the
    fitted models ``fitted`` ({model: fitted}, as interactive_session.fit_interactive)."""
    out, parts = {}, None
    for model, fit in fitted.items():
        key = fitted_key(dataset, model=model, sure=SURE, silent=SILENT_S, edges=P_EDGES, config=asdict(config),
                         calibration=asdict(calibration_config), fitted=type(fit).__name__,
                         seed=getattr(fit, "random_state", None)) if cache else None
        path = cache_dir() / "cost-policy" / f"{model}-{key}.json" if key else None
        cm = _read(path)
        if cm is None:
            if parts is None:  # calibrated once for all models
                parts = [prepare_participant(dataset, pid, calibration_config) for pid in dataset.participants]
            cm = learn_cost_model(training_traces(dataset, fit, model, parts, config))
            _write(path, cm)
        out[model] = CostPolicy(cm)
    return out


def _read(path) -> CostModel | None:
    if path is None or not path.is_file():
        return None
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
        return CostModel(tuple(d["q_x"]), tuple(d["q_y"]), tuple(tuple(x) for x in d["tau"]), d["answer_s"],
                         d["clarify_s"], d["n_rows"], d["n_wrong_guesses"])
    except (OSError, ValueError, KeyError, TypeError):  # damaged: learn again (and overwrite it)
        return None


def _write(path, cm: CostModel) -> None:
    if path is None:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(asdict(cm)), encoding="utf-8")
    os.replace(tmp, path)  # atomic: another run never reads half a file

