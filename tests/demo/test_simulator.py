"""Participant simulator: scenes, reproducibility, calibration to the paper's
recording, ground truth consistent with the signals, the timing-link null check."""
from __future__ import annotations

import json

import numpy as np
import pytest

from demo.participants.scene import make_scene
from demo.participants.simulate import TRUTH_FILE, simulate, simulate_to, truth_json
from demo.participants.simulation_config import SamplingConfig, SceneConfig, SimulationConfig, SpeechConfig
from fusion.data.reader import read_dataset
from fusion.data.writer import write_dataset
from robot_assets import catalog


def small(**kw) -> SimulationConfig:
    base = dict(participants=3, requests=4)
    base.update(kw)
    return SimulationConfig(**base)


@pytest.fixture(scope="module")
def event_run():
    return simulate(small(), seed=3)


@pytest.fixture(scope="module")
def pattern_run():
    return simulate(SimulationConfig(participants=4, requests=8), seed=4)


def test_every_block_has_a_twin_spaced_and_in_reach(rng):
    for k in range(20):
        rows = make_scene(rng, f"p{k}")
        assert len(rows) >= 12
        kinds = [(r["colour"], r["shape"], r["size"]) for r in rows]
        assert all(kinds.count(x) >= 2 for x in kinds)
        assert all(r["colour"] in catalog.COLOURS and r["shape"] in catalog.SHAPES and r["size"] in catalog.SIZES
                   for r in rows)
        xy = np.array([[r["x"], r["y"]] for r in rows])
        assert np.all((xy[:, 0] >= catalog.WORKSPACE_X[0]) & (xy[:, 0] <= catalog.WORKSPACE_X[1]))
        assert np.all((xy[:, 1] >= catalog.WORKSPACE_Y[0]) & (xy[:, 1] <= catalog.WORKSPACE_Y[1]))
        for i in range(len(rows)):
            for j in range(len(rows)):
                if i != j:
                    assert _gap(rows[i], rows[j]) >= 0.01, (rows[i], rows[j])


def _gap(a: dict, b: dict) -> float:
    """Smallest distance from a's footprint outline (densely sampled) to b's
    footprint rectangle, computed in b's own frame."""
    ga, gb = catalog.geometry(a["shape"], a["size"]), catalog.geometry(b["shape"], b["size"])
    s = np.linspace(-0.5, 0.5, 41)
    hl, hw = ga.length, ga.width
    outline = np.concatenate([np.column_stack([s * hl, np.full_like(s, hw / 2)]),
                              np.column_stack([s * hl, np.full_like(s, -hw / 2)]),
                              np.column_stack([np.full_like(s, hl / 2), s * hw]),
                              np.column_stack([np.full_like(s, -hl / 2), s * hw])])
    ca, sa = np.cos(a["yaw"]), np.sin(a["yaw"])
    world = outline @ np.array([[ca, sa], [-sa, ca]]) + (a["x"], a["y"])
    cb, sb = np.cos(b["yaw"]), np.sin(b["yaw"])
    local = (world - (b["x"], b["y"])) @ np.array([[cb, -sb], [sb, cb]])
    dx = np.maximum(np.abs(local[:, 0]) - gb.length / 2, 0.0)
    dy = np.maximum(np.abs(local[:, 1]) - gb.width / 2, 0.0)
    inside = (np.abs(local[:, 0]) <= gb.length / 2) & (np.abs(local[:, 1]) <= gb.width / 2)
    return 0.0 if inside.any() else float(np.min(np.hypot(dx, dy)))


def test_same_seed_same_bytes(tmp_path):
    a = simulate_to(tmp_path / "a", small(participants=2, requests=3), seed=5)
    b = simulate_to(tmp_path / "b", small(participants=2, requests=3), seed=5, jobs=2)  # and any number of workers
    c = simulate_to(tmp_path / "c", small(participants=2, requests=3), seed=6)
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert (a / "datapoints.csv").read_bytes() != (c / "datapoints.csv").read_bytes()


def test_event_and_fixed_rate_share_the_behaviour(event_run):
    _, truth_event = event_run
    ds60, truth60 = simulate(small(sampling=60), seed=3)
    assert truth_json(truth_event) == truth_json(truth60)
    # 60 Hz rows: every 1/60 s from 0 to the end of each request
    for k in range(len(ds60.requests)):
        t = ds60.request_rows(k)["t"]
        req = truth60["participants"][ds60.requests.participant_id[k]]["requests"][ds60.requests.request_id[k]]
        assert t[0] == 0.0 and t[-1] == pytest.approx(req["duration"], abs=1e-4)
        assert np.allclose(np.diff(t)[:-1], 1 / 60, atol=1e-4)


def test_written_dataset_reads_back(tmp_path, event_run):
    ds, truth = event_run
    folder = write_dataset(ds, tmp_path / "d")
    (folder / TRUTH_FILE).write_text(truth_json(truth))
    back = read_dataset(folder)
    assert back.equals(ds)
    assert json.loads((folder / TRUTH_FILE).read_text()) == json.loads(truth_json(truth))


def _facing(yaw, pitch):
    return np.stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), -np.sin(pitch)], axis=-1)


def _undistort(person_bias, gain, xy):
    # inverse of g' = g + bias + (gain - 1) g  (table centre at the origin)
    return (xy - np.asarray(person_bias)) / gain


def test_intended_events_are_on_the_target_in_the_signals():
    ds, truth = simulate(small(participants=3, requests=5, sampling=60), seed=11)
    objects = {(p, o): (x, y, z) for p, o, x, y, z in zip(*(ds.objects[c] for c in
                                                          ("participant_id", "object_id", "x", "y", "z")))}
    head_err, hand_err, n_point, n_preview = [], [], 0, 0
    for k in range(len(ds.requests)):
        pid, rid = ds.requests.participant_id[k], int(ds.requests.request_id[k])
        rows = ds.request_rows(k)
        person = truth["participants"][pid]["person"]
        req = truth["participants"][pid]["requests"][rid]
        target = np.array(objects[(pid, req["target_id"])])
        right_guess = [r["guess_time"] for r in req["rounds"] if r["correct"]]
        for e in req["events"]:
            if not e["intended"]:
                if e["role"] == "preview":  # watching the robot preview the right guess: the target, after it
                    assert e["object_id"] == req["target_id"] and e["onset"] >= right_guess[0]
                    n_preview += 1
                else:
                    assert e["object_id"] != req["target_id"]  # other distractors are never on the target
                continue
            assert e["object_id"] == req["target_id"]
            t = rows["t"]
            mid = (t > e["onset"] + 0.1) & (t < e["end"] - 0.05)
            if e["modality"] == "head":
                head = np.column_stack([rows[f"head_{a}"][mid] for a in "xyz"])
                d = _facing(rows["head_yaw"][mid], rows["head_pitch"][mid])
                ok = ~np.isnan(d[:, 0])
                s = (target[2] - head[ok, 2]) / d[ok, 2]  # ray meets the plane of the block centre
                hit = head[ok, :2] + s[:, None] * d[ok, :2]
                head_err += list(np.hypot(*(_undistort(person["head_bias"], person["head_gain"], hit)
                                            - target[:2]).T))
            else:
                side = e["modality"]
                tip = np.column_stack([rows[f"{side}_tip_{a}"][mid] for a in "xyz"])
                d = np.column_stack([rows[f"{side}_dir_{a}"][mid] for a in "xyz"])
                ok = ~np.isnan(d[:, 0])
                s = (target[2] - tip[ok, 2]) / d[ok, 2]
                hit = tip[ok, :2] + s[:, None] * d[ok, :2]
                hand_err += list(np.hypot(*(_undistort(person["hand_bias"][side], person["hand_gain"][side], hit)
                                            - target[:2]).T))
                n_point += 1
    assert len(head_err) > 200 and n_point > 0 and n_preview > 0
    # angular noise and drift of ~0.01-0.02 rad at ~0.8 m: a few centimetres; the
    # nearest other block is >= 0.1 m away
    assert np.median(head_err) < 0.04
    assert np.median(hand_err) < 0.06


def test_intended_events_follow_the_person_lags(event_run):
    _, truth = event_run
    lags = means = 0
    for p in truth["participants"].values():
        for req in p["requests"]:
            for inst in req["patterns"]:
                if inst["head_event"] >= 0 and inst["head_lag"] is not None:
                    ev = req["events"][inst["head_event"]]
                    assert ev["intended"] and inst["head_event"] in range(len(req["events"]))
                    assert inst["head_lag"] == pytest.approx(inst["speech_time"] - ev["onset"], abs=1e-3)
                    lags += 1
    # planned lags scatter around the person's lag by the per-event jitter
    for p in truth["participants"].values():
        for key, pattern in (("P1_head", "P1"), ("P3_head", "P3")):
            planned = [i["head_lag_planned"] for r in p["requests"] for i in r["patterns"]
                       if i["pattern"] == pattern and "head_lag_planned" in i]
            if len(planned) >= 4:
                assert abs(np.mean(planned) - p["lags"][key]) < 4 * 0.15 / np.sqrt(len(planned)) + 0.06
                means += 1
    # The guards leave enough cases (seeded: 40 lags, 3 person means) for this to mean something.
    assert lags >= 30 and means >= 3, (lags, means)


def _lag_stats(truth, pattern="P1"):
    """Realised head lags of the first pattern instance that owns its fixation."""
    out, durations, counts = [], [], []
    for p in truth["participants"].values():
        for req in p["requests"]:
            owned = [i for i in req["patterns"] if i["pattern"] == pattern and i["head_event"] >= 0]
            out += [i["head_lag"] - p["lags"][f"{pattern}_head"] for i in owned]
            ev = [e for e in req["events"] if e["intended"]]
            counts.append((len(ev), sorted(e["object_id"] for e in ev)))
            durations += sorted(round(e["end"] - e["onset"], 3) for e in ev)
    return np.array(out), durations, counts


def test_no_timing_link_keeps_events_but_breaks_the_lag():
    cfg = small(participants=4, requests=6)
    _, linked = simulate(cfg, seed=2)
    _, unlinked = simulate(cfg.with_(timing_link=False), seed=2)
    lag_l, dur_l, cnt_l = _lag_stats(linked)
    lag_u, dur_u, cnt_u = _lag_stats(unlinked)
    assert cnt_l == cnt_u  # same intended events (count and objects) per request
    assert sorted(dur_l) == pytest.approx(sorted(dur_u), abs=2e-3)
    # speech, wizard and duration untouched
    for pid in linked["participants"]:
        for a, b in zip(linked["participants"][pid]["requests"], unlinked["participants"][pid]["requests"]):
            assert a["words"] == b["words"] and a["rounds"] == b["rounds"] and a["duration"] == b["duration"]
    # linked: P1 lag within jitter of the person's lag; unlinked: spread over seconds
    assert np.median(np.abs(lag_l)) < 0.2
    assert np.median(np.abs(lag_u)) > 2.0
    # the looks at the target during the right guess's preview (just before "yes
    # that is it") follow the guess when linked, and are spread over the request when not
    def preview_onsets(truth):
        early, n = 0, 0
        for p in truth["participants"].values():
            for r in p["requests"]:
                shown = min(x["guess_time"] for x in r["rounds"] if x["correct"])
                ev = [e for e in r["events"] if e["role"] == "preview"]
                assert all(e["object_id"] == r["target_id"] for e in ev)
                early += sum(e["onset"] < shown for e in ev)
                n += len(ev)
        return early, n
    early_l, n_l = preview_onsets(linked)
    early_u, n_u = preview_onsets(unlinked)
    assert n_l > 10 and early_l == 0
    assert n_u > 10 and early_u > n_u / 4


def test_calibration_to_the_paper_recording():
    # the paper: 600 requests, 429 min (42.9 s a request), 30705 datapoints (51.2 a request)
    ds, truth = simulate(SimulationConfig(participants=10, requests=20), seed=1)
    durations = [r["duration"] for p in truth["participants"].values() for r in p["requests"]]
    assert np.mean(durations) == pytest.approx(429 * 60 / 600, rel=0.15)
    assert len(ds.datapoints) / len(ds.requests) == pytest.approx(30705 / 600, rel=0.25)
    assert min(durations) < 25 and max(durations) > 70  # requests vary
    # calibration: 14 points x 1950 ms at 60 Hz per modality and participant
    cal = ds.calibration
    for pid in ds.participants:
        for modality in ("head", "left", "right"):
            sel = (cal["participant_id"] == pid) & (cal["modality"] == modality)
            assert len(set(cal["point_id"][sel])) == 14
            t = cal["t"][sel & (cal["point_id"] == "c00")]
            assert t[0] == 0.0 and t[-1] < 1.95 and len(t) == 117


def test_default_dataset_is_cached_and_written_atomically(tmp_path, monkeypatch):
    import demo.default_data as dd
    import demo.participants.simulate as sim

    monkeypatch.setenv("MRFETCH_CACHE", str(tmp_path / "cache"))
    calls = []
    real = sim.simulate_to

    def tiny(folder, config, seed, **kw):  # the default config, shrunk to keep the test fast
        calls.append(folder)
        return real(folder, config.with_(participants=1, requests=2), seed, **kw)

    monkeypatch.setattr(sim, "simulate_to", tiny)
    first = dd.default_dataset()
    assert first.parent == tmp_path / "cache" and (first / "datapoints.csv").is_file()
    before = (first / "datapoints.csv").stat().st_mtime_ns
    assert dd.default_dataset() == first and len(calls) == 1  # re-used, not regenerated
    assert (first / "datapoints.csv").stat().st_mtime_ns == before
    assert read_dataset(first).meta["sampling"] == "event"

    def interrupted(folder, config, seed, **kw):
        (folder / "objects.csv").write_text("half")
        raise KeyboardInterrupt

    monkeypatch.setattr(sim, "simulate_to", interrupted)
    with pytest.raises(KeyboardInterrupt):
        dd.default_dataset("60")
    left = sorted(p.name for p in (tmp_path / "cache").iterdir() if not p.name.endswith(".lock"))
    assert left == [first.name]  # nothing half-written (the lock files stay, see docs/reliability.md)
    with pytest.raises(ValueError, match="kind"):
        dd.default_dataset("fast")


def test_default_data_fingerprint_follows_the_simulators_source(tmp_path, monkeypatch):
    import shutil

    import demo.default_data as dd

    cfg = SimulationConfig()
    before = dd.fingerprint(cfg)
    assert dd.fingerprint(cfg) == before and dd.fingerprint(cfg.with_(requests=3)) != before
    copy = tmp_path / "participants"
    shutil.copytree(dd.SIMULATOR_SOURCE, copy)
    monkeypatch.setattr(dd, "SIMULATOR_SOURCE", copy)
    assert dd.fingerprint(cfg) == before  # the same source
    behaviour = copy / "behaviour.py"
    behaviour.write_text(behaviour.read_text().replace("return round(float(x), 3)", "return round(float(x), 2)"))
    assert dd.fingerprint(cfg) != before  # changed behaviour, same parameters: not the cached data


def test_docs_list_every_parameter_with_its_default():
    import dataclasses
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "simulator.md").read_text()
    cfg = SimulationConfig()
    groups = [cfg] + [getattr(cfg, f.name) for f in dataclasses.fields(cfg)
                      if dataclasses.is_dataclass(getattr(cfg, f.name))]
    missing = []
    for group in groups:
        for f in dataclasses.fields(group):
            value = getattr(group, f.name)
            if not dataclasses.is_dataclass(value) and f"| `{f.name}` | `{value!r}` |" not in text:
                missing.append(f"{type(group).__name__}.{f.name}={value!r}")
    assert not missing, missing


def _words(n, rng):
    from demo.participants.utterances import Word

    t = np.cumsum(rng.uniform(0.2, 0.5, n))
    vocab = ["red", "blue", "small", "this", "give", "me", "the", "block"]
    return [Word(vocab[i % len(vocab)], float(a), float(a) + 0.15, "other", False, 0, 0) for i, a in enumerate(t)]


def test_recogniser_deletes_substitutes_and_revises(rng):
    from demo.participants.simulation_config import SpeechConfig
    from demo.participants.utterances import Recogniser

    words = _words(3000, rng)
    rec = Recogniser(np.random.default_rng(1), SpeechConfig(p_delete=0.1, p_substitute=0.2, p_revise=1.0))
    rec.hear(words)
    deleted = np.isnan(rec.word_update)
    # binomial(3000, 0.1): 5 standard deviations
    assert abs(deleted.mean() - 0.1) < 5 * np.sqrt(0.1 * 0.9 / 3000)
    shown = [w for w, d in zip(words, deleted) if not d]
    final = rec.texts[-1].split()
    assert len(final) == len(shown) == len(rec.times)
    # with p_revise = 1 every substitution but possibly the last word is fixed later
    assert final[:-1] == [w.text for w in shown][:-1]
    first_seen = [rec.texts[k].split()[k] for k in range(len(rec.texts))]
    wrong_first = np.mean([a != w.text for a, w in zip(first_seen, shown)])
    assert abs(wrong_first - 0.2) < 5 * np.sqrt(0.2 * 0.8 / len(shown))
    lo, hi = SpeechConfig().latency
    ends = np.array([w.end for w in shown])
    times = np.array(rec.times)
    assert np.all(np.diff(times) > 0) and np.all(times - ends >= lo - 1e-3)
    # latency adds up only when updates queue behind each other
    assert np.median(times - ends) < hi
    never = Recogniser(np.random.default_rng(1), SpeechConfig(p_delete=0.0, p_substitute=0.2, p_revise=0.0))
    never.hear(words)
    kept_wrong = np.mean([a != w.text for a, w in zip(never.texts[-1].split(), words)])
    assert abs(kept_wrong - 0.2) < 5 * np.sqrt(0.2 * 0.8 / len(words))


def test_rows_follow_the_spec(event_run):
    ds, truth = event_run
    dp = ds.datapoints
    for k in range(len(ds.requests)):
        rows = ds.request_rows(k)
        t = rows["t"]
        assert t[0] == 0.0 and np.all(np.diff(t) > 0)
        pid = ds.requests.participant_id[k]
        scene = set(ds.objects_of(pid)["object_id"])
        assert set(rows["wizard_guess_id"]) - {""} <= scene and set(rows["target_id"]) <= scene
        assert rows["wizard_guess_id"][-1] == rows["target_id"][0]  # ends on the right guess
        assert rows["speech_text"][0] == "" and "yes" in rows["speech_text"][-1].split()  # confirmed
        assert truth["participants"][pid]["requests"][int(ds.requests.request_id[k])]["outcome"] == "confirmed"
    for text in set(dp["speech_text"]) - {""}:
        assert text == text.lower() and text == " ".join(text.split())
    assert set(np.unique(dp["speaking"])) == {0, 1}


def test_tracking_losses_empty_every_field_of_the_modality(pattern_run):
    dp = pattern_run[0].datapoints
    for prefix, flag in (("head_", "head_fixation"), ("left_", "left_pointing"), ("right_", "right_pointing")):
        cols = [c for c in dp.columns if c.startswith(prefix) and c != flag]
        lost = dp[flag] == -1
        assert lost.any() and (~lost).any()
        for c in cols:
            assert np.array_equal(np.isnan(dp[c]), lost), c


def test_each_pattern_instance_starts_its_own_interval_at_its_planned_onset(pattern_run):
    _, truth = pattern_run
    cfg = SimulationConfig()
    share_limit = cfg.head.fixation_min + cfg.head.refixation_gap[1] + 2e-3
    owners = shared = 0
    for p in truth["participants"].values():
        for req in p["requests"]:
            for inst in req["patterns"]:
                for mod in ("head", "point"):
                    if inst[f"{mod}_lag"] is None:
                        continue
                    planned, real = inst[f"{mod}_lag_planned"], inst[f"{mod}_lag"]
                    # moved to the earliest onset its phase allows (the request's start, after a preview's look)
                    clipped = inst.get("clipped" if mod == "head" else "point_clipped", False)
                    if inst[f"{mod}_owner"]:
                        owners += 1
                        assert clipped or real == pytest.approx(planned, abs=1e-3), inst
                    else:  # shares an interval that started a moment earlier
                        shared += 1
                        assert -1e-3 <= real - planned <= share_limit, inst
    assert owners > 4 * shared  # re-fixation is the rule, sharing the exception


def test_flagged_onsets_are_rising_edges_of_the_event_rows(pattern_run):
    ds, truth = pattern_run
    lo, hi = SimulationConfig().head.detect_delay
    edges = checked = 0
    for k in range(len(ds.requests)):
        pid, rid = ds.requests.participant_id[k], int(ds.requests.request_id[k])
        rows = ds.request_rows(k)
        req = truth["participants"][pid]["requests"][rid]
        for inst in req["patterns"]:
            for mod, flag in (("head", "head_fixation"), ("point", f"{inst['hand']}_pointing")):
                t_flag = inst[f"{mod}_onset_flagged"]
                if t_flag is None:
                    continue
                assert inst[f"{mod}_lag_flagged"] == pytest.approx(inst["speech_time"] - t_flag, abs=1e-3)
                onset = req["events"][inst[f"{mod}_event"]]["onset"]
                if mod == "head":
                    assert lo - 1e-3 <= t_flag - onset <= hi + 1e-3
                else:
                    assert t_flag == onset
                i = int(np.searchsorted(rows["t"], t_flag - 5e-4))
                assert rows["t"][i] == pytest.approx(t_flag, abs=1e-3)  # a row at every flagged onset
                if rows[flag][i] == -1 or rows[flag][i - 1] == -1:
                    continue  # tracking lost
                checked += 1
                edges += rows[flag][i] == 1 and rows[flag][i - 1] == 0
    # a spurious flag just before an onset can hide an edge, rarely
    assert checked > 100 and edges >= 0.97 * checked


@pytest.mark.parametrize("change, message", [
    (dict(participants=0), "participants must be >= 1"),
    (dict(sampling="fast"), "sampling must be"),
    (dict(sampling=True), "sampling must be"),
    (dict(output=SamplingConfig(event_triggers=("hypothesis", "blink"))), "unknown event triggers"),
    (dict(scene=SceneConfig(copies=1)), "twin"),
    (dict(speech=SpeechConfig(first_attribute_scale=1.5)), "first_attribute_scale"),
])
def test_config_rejects_bad_values_with_their_name(change, message):
    with pytest.raises(ValueError, match=message):
        SimulationConfig(**change)
