"""mrfetch evaluate: statistics against scipy and hand computations, the fold
runner (parallel == serial, warnings and busy-time hook), and the CLI outputs."""
from __future__ import annotations

import contextlib
import json
import math
import shutil
import warnings

import numpy as np
import pytest
from scipy import stats
from sklearn.exceptions import ConvergenceWarning

from demo.cli import main
from fusion.config import MODELS as ALL_MODELS
from fusion.config import PAPER_MODELS as MODELS
from fusion.config import FilterConfig
from fusion.data.dataset import Dataset, Table
from fusion.data.reader import read_dataset
from fusion.evaluation.folds import fold_batches, prepare
from fusion.evaluation.metrics import (
    PROTOCOLS,
    evaluate_results,
    mean_se,
    paired_test,
    paired_tests,
    participant_metrics,
    summarise,
)
from fusion.evaluation.report import json_text, markdown_report, text_report, to_json
from fusion.evaluation.runner import by_threshold, run_folds
from fusion.evaluation.sweep import plot_sweep, sweep_table, sweep_thresholds
from fusion.filter.replay import ReplayResult
from fusion.temporal.tp_model import TemporalPriorWarning


def _result(attempts: list[tuple[int, float, bool, bool]], n_requests: int, onset=None) -> ReplayResult:
    """A ReplayResult from an attempt log [(request, t, voluntary, correct)], the
    per-request arrays derived here by the definitions (independently of replay)."""
    onset = np.zeros(n_requests) if onset is None else np.asarray(onset, float)
    req = np.array([a[0] for a in attempts], np.int64)
    t = np.array([a[1] for a in attempts], float)
    vol = np.array([a[2] for a in attempts], bool)
    ok = np.array([a[3] for a in attempts], bool)
    fc, fv, mc = (np.zeros(n_requests, bool) for _ in range(3))
    ft, mt = np.full(n_requests, np.nan), np.full(n_requests, np.nan)
    n = np.zeros(n_requests, np.int64)
    for r in range(n_requests):
        sel = np.flatnonzero(req == r)
        n[r] = sel.size
        if sel.size:
            fc[r], fv[r], ft[r] = ok[sel[0]], vol[sel[0]], t[sel[0]] - onset[r]
            mc[r], mt[r] = ok[sel].any(), t[sel[-1]] - onset[r]
    log = {"request": req, "t": t, "slot": np.zeros(len(req), np.int64), "belief": np.ones(len(req)),
           "voluntary": vol, "correct": ok}
    return ReplayResult(log, fc, ft, fv, mc, mt, n, np.zeros((n_requests, 2)))


# --- statistics: no data needed ------------------------------------------------------------------


def test_participant_metrics_by_hand():
    res = _result([(0, 1.0, True, False), (0, 5.0, True, True),   # wrong, then right
                   (1, 2.0, False, True),                           # forced, right
                   (2, 3.0, True, True),                            # right at once
                   (3, 4.0, True, False), (3, 8.0, False, False)],  # wrong, forced wrong
                  4)
    first = participant_metrics(res, "first", "p")
    assert (first.accuracy, first.time, first.attempts) == (50.0, 2.5, 1.0)
    assert (first.forced, first.decisions) == (1, 4)
    multi = participant_metrics(res, "multiple", "p")
    assert (multi.accuracy, multi.time, multi.attempts) == (75.0, 4.5, 1.5)
    assert (multi.forced, multi.decisions) == (2, 6)
    assert multi.forced_share == pytest.approx(2 / 6)
    with pytest.raises(ValueError, match="unknown protocol"):
        participant_metrics(res, "third")


def test_request_without_decision_is_wrong_and_has_no_time():
    res = _result([(0, 2.0, True, True)], 2)
    m = participant_metrics(res, "first")
    assert m.accuracy == 50.0 and m.time == 2.0 and m.attempts == 0.5 and m.decisions == 1


def test_mean_se_matches_hand_and_scipy(rng):
    v = rng.normal(10, 3, 7)
    mean, se = mean_se(v)
    hand = math.sqrt(sum((x - v.mean()) ** 2 for x in v) / (len(v) - 1)) / math.sqrt(len(v))
    assert mean == pytest.approx(sum(v) / len(v)) and se == pytest.approx(hand)
    assert se == pytest.approx(stats.sem(v))
    assert math.isnan(mean_se([4.0])[1]) and mean_se([4.0])[0] == 4.0
    assert mean_se([1.0, np.nan, 3.0]) == pytest.approx((2.0, 1.0))  # NaN left out


@pytest.mark.parametrize("alternative", ["greater", "less"])
def test_paired_test_matches_scipy_and_hand(rng, alternative):
    a = rng.normal(50, 10, 6)
    b = a + rng.normal(3, 4, 6)
    t, df, p, n, md, note = paired_test(a, b, alternative)
    ref = stats.ttest_rel(b, a, alternative=alternative)
    assert t == pytest.approx(ref.statistic) and p == pytest.approx(ref.pvalue) and df == 5 and n == 6
    d = b - a
    t_hand = d.mean() / (d.std(ddof=1) / math.sqrt(len(d)))
    p_hand = stats.t.sf(t_hand, len(d) - 1) if alternative == "greater" else stats.t.cdf(t_hand, len(d) - 1)
    assert t == pytest.approx(t_hand) and p == pytest.approx(p_hand) and md == pytest.approx(d.mean())
    assert note == ""


def test_paired_test_degenerate_cases():
    t, df, p, n, _, note = paired_test([1.0], [2.0], "greater")
    assert math.isnan(p) and math.isnan(t) and n == 1 and "fewer than 2" in note
    t, df, p, n, md, note = paired_test([1.0, 2.0, 3.0], [2.0, 3.0, 4.0], "greater")
    assert math.isnan(p) and df == 2 and md == 1.0 and "zero variance" in note
    # a participant without a time (NaN) drops out of the pairs
    t, df, p, n, _, _ = paired_test([1.0, 2.0, np.nan, 5.0], [2.0, 4.0, 3.0, 5.5], "greater")
    ref = stats.ttest_rel([2.0, 4.0, 5.5], [1.0, 2.0, 5.0], alternative="greater")
    assert n == 3 and p == pytest.approx(ref.pvalue)


def _three_models(rng, n_participants=5, n_requests=6):
    """Fake results where BF+TP is right more often and faster than BF."""
    out = {}
    for k in range(n_participants):
        per = {}
        for j, m in enumerate(MODELS):
            att = []
            for r in range(n_requests):
                right = rng.random() < 0.3 + 0.25 * j
                att.append((r, float(rng.uniform(10, 20) - 3 * j), bool(rng.random() < 0.8), right))
                if not right:
                    att.append((r, 25.0, False, bool(rng.random() < 0.5)))
            per[m] = _result(att, n_requests)
        out[f"p{k:02d}"] = per
    return out


def test_paired_tests_pairs_protocols_directions(rng):
    per = _three_models(rng)
    summaries = {m: {p: summarise({pid: r[m] for pid, r in per.items()}, p) for p in PROTOCOLS} for m in MODELS}
    tests = paired_tests(summaries)
    keys = [(t.a, t.b, t.protocol, t.metric) for t in tests]
    assert keys == [(a, b, p, mt) for a, b in (("bf", "bf+tp"), ("bf+tp", "bf+tp+oa"))
                    for p in PROTOCOLS for mt in ("accuracy", "time")]
    for t in tests:
        a = summaries[t.a][t.protocol].values(t.metric)
        b = summaries[t.b][t.protocol].values(t.metric)
        alt = "greater" if t.metric == "accuracy" else "less"
        assert t.alternative == alt
        assert t.p == pytest.approx(stats.ttest_rel(b, a, alternative=alt).pvalue)
    # only the pairs whose models both ran
    assert {(t.a, t.b) for t in paired_tests({m: summaries[m] for m in ("bf", "bf+tp")})} == {("bf", "bf+tp")}


def test_json_shape_and_values(rng):
    per = _three_models(rng)
    ev = evaluate_results(per, "somewhere", 0.85)
    doc = json.loads(json_text(ev))
    assert set(doc) >= {"dataset", "threshold", "models", "tests"}
    assert doc["dataset"] == "somewhere" and doc["threshold"] == 0.85 and list(doc["models"]) == list(MODELS)
    for m in MODELS:
        assert set(doc["models"][m]) == {"first", "multiple"}
        for p in PROTOCOLS:
            M = doc["models"][m][p]
            assert set(M) >= {"accuracy_mean", "accuracy_se", "time_mean", "time_se", "attempts_mean",
                              "forced_share", "per_participant"}
            pp = M["per_participant"]
            assert [x["participant_id"] for x in pp] == list(per)
            assert all(set(x) >= {"participant_id", "accuracy", "time", "attempts"} for x in pp)
            acc = [x["accuracy"] for x in pp]
            assert M["accuracy_mean"] == pytest.approx(np.mean(acc))
            assert M["accuracy_se"] == pytest.approx(stats.sem(acc))
            assert M["time_mean"] == pytest.approx(np.mean([x["time"] for x in pp]))
    assert len(doc["tests"]) == 8
    for t in doc["tests"]:
        assert set(t) >= {"a", "b", "protocol", "metric", "p"} and isinstance(t["p"], float)
    # first protocol: one attempt per request by definition
    assert doc["models"]["bf"]["first"]["attempts_mean"] == 1.0


def test_nan_is_null_in_json_and_reported_in_text():
    same = _result([(0, 1.0, True, True)], 1)
    ev = evaluate_results({"a": {"bf": same, "bf+tp": same}, "b": {"bf": same, "bf+tp": same}}, "d", 0.85)
    doc = to_json(ev)
    assert all(t["p"] is None and t["note"] for t in doc["tests"])
    text = text_report(ev)
    assert "zero variance" in text and "BF+TP" in text
    assert "| BF |" in markdown_report(ev)


def test_sweep_thresholds():
    ths = sweep_thresholds()
    assert len(ths) == 50 and ths[0] == 0.5 and ths[-1] == 0.99
    assert np.allclose(np.diff(ths), 0.01)
    assert sweep_thresholds(step=0.2) == [0.5, 0.7, 0.9, 0.99]
    with pytest.raises(ValueError):
        sweep_thresholds(0.9, 0.5)


# --- on a small simulated dataset ----------------------------------------------------------------

THRESHOLDS = (0.7, 0.85)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    from demo.participants.simulate import simulate_to
    from demo.participants.simulation_config import SceneConfig, SimulationConfig

    cfg = SimulationConfig(participants=3, requests=3, scene=SceneConfig(n_objects=8))
    return simulate_to(tmp_path_factory.mktemp("eval") / "ds", cfg, seed=0)


@contextlib.contextmanager
def quiet_priors():
    """Ignore the prior warnings that training sets this tiny are expected to raise."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TemporalPriorWarning)
        warnings.simplefilter("ignore", ConvergenceWarning)
        yield


@pytest.fixture(scope="module")
def prepared(folder):
    return prepare(read_dataset(folder))


@pytest.fixture(scope="module")
def serial(prepared):
    with quiet_priors():
        return run_folds(prepared, MODELS, thresholds=THRESHOLDS, progress=False)


def _same(x: ReplayResult, y: ReplayResult) -> bool:
    arrays = ("first_correct", "first_time", "first_voluntary", "multi_correct", "multi_time", "n_attempts")
    return (all(np.array_equal(getattr(x, k), getattr(y, k), equal_nan=True) for k in arrays)
            and all(np.array_equal(x.attempts[k], y.attempts[k]) for k in x.attempts))


def test_parallel_equals_serial(prepared, serial):
    with quiet_priors():
        par = run_folds(prepared, MODELS, thresholds=THRESHOLDS, jobs=2, progress=False)
    assert list(par) == list(serial) == prepared.participants
    for pid in serial:
        for m in MODELS:
            for th in THRESHOLDS:
                assert _same(serial[pid][m][th], par[pid][m][th]), (pid, m, th)


def test_metrics_agree_with_the_attempt_log(serial):
    """Per-participant numbers recomputed from the raw attempt log of each replay."""
    for pid, per in by_threshold(serial, 0.85).items():
        for m, res in per.items():
            log = res.attempts
            R = len(res.n_attempts)
            firsts = [np.flatnonzero(log["request"] == r)[0] for r in range(R)]
            first = participant_metrics(res, "first", pid)
            assert first.accuracy == pytest.approx(100 * np.mean(log["correct"][firsts]))
            assert first.forced == int((~log["voluntary"][firsts]).sum())
            multi = participant_metrics(res, "multiple", pid)
            assert multi.accuracy == pytest.approx(
                100 * np.mean([log["correct"][log["request"] == r].any() for r in range(R)]))
            assert multi.attempts == pytest.approx(len(log["request"]) / R)
            assert multi.decisions == len(log["request"])
            assert multi.time >= first.time - 1e-12  # the last attempt is never before the first


def _warn_in_fold(prepared, held):
    warnings.warn(f"hello from fold {held}", UserWarning)
    return None


def _never_free_again(prepared, held):
    return lambda r, slot: math.inf


def test_fold_warnings_reach_the_caller_from_workers(prepared):
    with pytest.warns(UserWarning) as caught:
        run_folds(prepared, ("bf",), jobs=2, busy_time_for=_warn_in_fold, folds=[0, 1], progress=False)
    assert sorted(str(w.message) for w in caught) == [
        "hello from fold 0 [fold(s) holding out p01]", "hello from fold 1 [fold(s) holding out p02]"]


def _after_first_wrong_voluntary(log):
    """Per request with a wrong voluntary guess: the indices of the attempts after the first one."""
    out = []
    for r in np.unique(log["request"]):
        sel = np.flatnonzero(log["request"] == r)
        wrong_vol = np.flatnonzero(log["voluntary"][sel] & ~log["correct"][sel])
        if wrong_vol.size:
            out.append(sel[wrong_vol[0] + 1:])
    return out


def test_busy_time_hook_blocks_voluntary_decisions(prepared):
    res = run_folds(prepared, ("bf",), thresholds=[0.5], busy_time_for=_never_free_again, progress=False)
    free = run_folds(prepared, ("bf",), thresholds=[0.5], progress=False)
    checked = 0
    for per in res.values():
        log = per["bf"][0.5].attempts
        for after in _after_first_wrong_voluntary(log):
            # The robot is busy for ever: only the final forced guess may follow.
            assert len(after) <= 1 and not log["voluntary"][after].any()
            checked += 1
    # Enough cases, and without the hook a voluntary guess does follow a wrong one in some.
    unblocked = sum(per["bf"][0.5].attempts["voluntary"][after].any() for per in free.values()
                    for after in _after_first_wrong_voluntary(per["bf"][0.5].attempts))
    assert checked >= 3 and unblocked >= 1, (checked, unblocked)


def _perturbed_last_request(dataset, pid):
    """The dataset with participant ``pid``'s last request changed (head turned, time stretched)."""
    cols = {k: v.copy() for k, v in dataset.datapoints.columns.items()}
    mine = cols["participant_id"] == pid
    sel = mine & (cols["request_id"] == cols["request_id"][mine].max())
    cols["head_yaw"][sel] += 0.3
    cols["t"][sel] *= 1.5
    return Dataset(dict(dataset.meta), dataset.objects, Table(cols), dataset.calibration, dataset.source)


def test_no_fold_learns_from_the_participant_it_holds_out(folder):
    """Leave-one-participant-out: changing participant k's rows changes what every other
    fold learns (its batch of evidence differs), but not what fold k learns: k's
    requests before the changed one get exactly the same evidence (BF+TP+OA* included:
    its choice of adaptation never sees k)."""
    dataset = read_dataset(folder)
    base = prepare(dataset)
    pids = dataset.participants
    compared = 0
    with quiet_priors():
        batches = [fold_batches(base, j, ALL_MODELS, FilterConfig()) for j in range(len(pids))]
        for k, pid in enumerate(pids):
            changed = prepare(_perturbed_last_request(dataset, pid))
            for j in range(len(pids)):
                other = fold_batches(changed, j, ALL_MODELS, FilterConfig())
                for m in ALL_MODELS:
                    a, b = batches[j][m], other[m]
                    if j == k:
                        n = a.offsets[-2]  # rows of k's requests before the last
                        assert n > 0
                        np.testing.assert_array_equal(a.cont[:n], b.cont[:n], err_msg=f"fold {k} {m}")
                        np.testing.assert_array_equal(a.disc[:n], b.disc[:n], err_msg=f"fold {k} {m}")
                    else:
                        assert not (np.array_equal(a.cont, b.cont) and np.array_equal(a.disc, b.disc)), (k, j, m)
                    compared += 1
    assert compared == len(pids) ** 2 * len(ALL_MODELS) and len(pids) >= 3


def test_runner_rejects_bad_arguments(prepared):
    with pytest.raises(ValueError, match="unknown model"):
        run_folds(prepared, ("bf", "nope"))
    with pytest.raises(ValueError, match="backend"):
        run_folds(prepared, ("bf",), backend="spark")
    with pytest.raises(ValueError, match="scheduler"):
        run_folds(prepared, ("bf",), backend="dask")
    with pytest.raises(ValueError, match="jobs"):
        run_folds(prepared, ("bf",), jobs=0)


def test_cli_outputs_match_the_runner(folder, serial, tmp_path, capsys):
    out_json, out_md, renders = tmp_path / "ev.json", tmp_path / "ev.md", tmp_path / "renders"
    with quiet_priors():
        rc = main(["evaluate", str(folder), "--json", str(out_json), "--markdown", str(out_md), "--quiet",
                   "--sweep", "--sweep-step", "0.2", "--out", str(renders)])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "Table 1" in printed and "Table 2" in printed and "BF+TP+OA" in printed
    doc = json.loads(out_json.read_text())
    ref = to_json(evaluate_results(by_threshold(serial, 0.85), str(folder), 0.85, MODELS))
    for m in MODELS:
        for p in PROTOCOLS:
            assert doc["models"][m][p] == ref["models"][m][p]
    assert doc["tests"] == ref["tests"] and doc["seed"] == 0 and doc["threshold"] == 0.85
    assert "| BF+TP+OA |" in out_md.read_text()
    # the sweep: every threshold, and the value at 0.7 is the runner's
    sw = doc["sweep"]
    assert sw["thresholds"] == [0.5, 0.7, 0.85, 0.9, 0.99]
    ref07 = evaluate_results(by_threshold(serial, 0.7), "", 0.7, MODELS)
    k = sw["thresholds"].index(0.7)
    assert sw["models"]["bf+tp"]["first"]["accuracy_mean"][k] == pytest.approx(
        ref07.summaries["bf+tp"]["first"].accuracy_mean)
    import matplotlib.image

    img = matplotlib.image.imread(renders / "sweep.png")
    assert img.shape[0] > 300 and img.shape[1] > 800
    assert np.unique(img.reshape(-1, img.shape[-1])[:, :3], axis=0).shape[0] > 20  # lines drawn, not blank


def test_plot_sweep_draws_each_model(serial, tmp_path):
    table = sweep_table(serial, THRESHOLDS)
    plot_sweep(table, tmp_path / "a.png", mark=0.85)
    import matplotlib.image

    img = matplotlib.image.imread(tmp_path / "a.png")[:, :, :3]
    # matplotlib's default cycle colours of the three lines are present
    for hex_colour in ("#1f77b4", "#ff7f0e", "#2ca02c"):
        rgb = np.array([int(hex_colour[i:i + 2], 16) / 255 for i in (1, 3, 5)])
        assert (np.abs(img - rgb).max(axis=-1) < 0.02).sum() > 20, hex_colour


def test_cli_bad_models_exit_2(folder, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", str(folder), "--models", "bf,bf+xx"])
    assert exc.value.code == 2
    assert "unknown model(s) 'bf+xx'" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["evaluate", "--threshold", "0"], "the threshold must be in (0, 1]"),
    (["evaluate", "--seed", "-1"], "the seed must be >= 0"),
    (["demo", "--threshold", "1.5"], "the threshold must be in (0, 1]"),
    (["demo", "--seed", "x"], "expected a non-negative integer"),
    (["demo", "--requests", "0"], "expected a positive integer"),
    (["simulate", "out", "--seed", "-2"], "the seed must be >= 0"),
    (["render", "d", "--participant", "p", "--request", "0", "--seed", "-1"], "the seed must be >= 0"),
])
def test_cli_threshold_and_seed_are_checked_alike_by_every_command(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_cli_dataset_error_exit_2(folder, tmp_path, capsys):
    bad = tmp_path / "bad"
    shutil.copytree(folder, bad)
    lines = (bad / "datapoints.csv").read_text().splitlines()
    cells = lines[2].split(",")
    cells[2] = "soon"  # column t
    lines[2] = ",".join(cells)
    (bad / "datapoints.csv").write_text("\n".join(lines) + "\n")
    assert main(["evaluate", str(bad), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "is not a valid dataset" in err and "datapoints.csv:3: t:" in err


def test_cli_backend_dask_needs_scheduler(folder, capsys):
    assert main(["evaluate", str(folder), "--backend", "dask"]) == 2
    assert "--scheduler" in capsys.readouterr().err


@pytest.mark.parametrize("models, message", [
    (("bf", "nope"), "unknown model(s) 'nope'; choose from bf, bf+tp, bf+tp+oa"),
    ((), "unknown model(s) (none given)"),
    (("bf+tp", "bf", "bf+tp"), "model(s) 'bf+tp' listed twice"),
])
def test_every_entry_point_checks_model_lists_with_the_one_rule(models, message):
    import argparse

    from demo.cli.args import models_arg
    from demo.loop.robot_cost import evaluate_with_robot
    from demo.loop.fitting import fit_filter
    from fusion.config import check_models

    checks = [lambda: check_models(models), lambda: run_folds(None, models),
              lambda: evaluate_with_robot(None, None, models)]
    if models == ("bf", "nope"):  # the demo runs one model
        checks.append(lambda: fit_filter(None, "p", "nope"))
    for check in checks:
        with pytest.raises(ValueError) as exc:
            check()
        assert message in str(exc.value)
    with pytest.raises(argparse.ArgumentTypeError) as exc:
        models_arg(",".join(models))
    assert message in str(exc.value)


def test_model_lists_come_back_in_the_papers_order():
    from demo.cli.args import models_arg
    from fusion.config import check_models

    assert check_models(["bf+tp+oa", "bf"]) == ("bf", "bf+tp+oa")
    assert check_models("bf+tp") == ("bf+tp",)  # one name is a list of one
    assert models_arg(" bf+tp+oa, bf+tp ,") == ("bf+tp", "bf+tp+oa")


def test_nan_and_infinity_become_null_at_any_depth():
    from fusion.evaluation.report import nan_to_none

    doc = {"a": math.nan, "b": [1.0, (math.inf, -math.inf, {"c": math.nan, "d": 2})], "e": "nan", "f": None}
    assert json.loads(json.dumps(nan_to_none(doc), allow_nan=False)) == {
        "a": None, "b": [1.0, [None, None, {"c": None, "d": 2}]], "e": "nan", "f": None}


def test_mean_plus_minus_se_cells():
    from fusion.evaluation.report import plus_minus

    assert plus_minus(1.234, 0.056, ".2f", "%") == "1.23% +- 0.06%"
    assert plus_minus(1.234, math.nan, ".1f") == "1.2"
    assert plus_minus(math.nan, 0.1, ".1f") == "-" and plus_minus(None, None, ".1f") == "-"
    assert plus_minus(2.0, 0.5, ".3f", sign="±") == "2.000 ± 0.500"


def test_the_chosen_adaptation_is_tested_against_bf_tp_and_the_papers_oa(rng):
    per = _three_models(rng)
    for pid, row in per.items():  # BF+TP+OA*: BF+TP's results, one request of each person more right
        star = row["bf+tp"]
        row["bf+tp+oa*"] = ReplayResult(star.attempts, star.first_correct | (np.arange(len(star.first_correct)) == 0),
                                        star.first_time, star.first_voluntary, star.multi_correct, star.multi_time,
                                        star.n_attempts, star.final_belief)
    ev = evaluate_results(per, "", 0.85, ("bf", "bf+tp", "bf+tp+oa", "bf+tp+oa*"))
    pairs = list(dict.fromkeys((t.a, t.b) for t in ev.tests))
    assert pairs == [("bf", "bf+tp"), ("bf+tp", "bf+tp+oa"), ("bf+tp", "bf+tp+oa*"), ("bf+tp+oa", "bf+tp+oa*")]
    first = {(t.a, t.b): t for t in ev.tests if t.protocol == "first" and t.metric == "accuracy"}
    a = ev.summaries["bf+tp"]["first"].values("accuracy")
    b = ev.summaries["bf+tp+oa*"]["first"].values("accuracy")
    assert first["bf+tp", "bf+tp+oa*"].p == pytest.approx(stats.ttest_rel(b, a, alternative="greater").pvalue)
    assert "BF+TP+OA* > BF+TP" in text_report(ev) and "BF+TP+OA* > BF+TP+OA" in text_report(ev)


def test_cli_runs_the_chosen_adaptation_only_when_asked(folder, capsys):
    with quiet_priors():
        assert main(["evaluate", str(folder), "--quiet"]) == 0
    assert "BF+TP+OA*" not in capsys.readouterr().out  # the default stays the paper's three
    with quiet_priors():
        assert main(["evaluate", str(folder), "--quiet", "--models", "bf+tp+oa*,bf+tp"]) == 0
    out = capsys.readouterr().out
    assert "BF+TP+OA*" in out and "BF+TP+OA* > BF+TP" in out and "BF+TP+OA* > BF+TP+OA" not in out
