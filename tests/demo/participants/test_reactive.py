"""Reactive simulated people (demo.participants.reactive): the Participant
protocol, their reactions to previews, waiting and giving up, and the
recordings that come from the same people talking to the simulated wizard."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from demo.loop.commit_policy import SilenceClock
from demo.participants.protocol import Participant, load_factory
from demo.participants.reactive import ReactivePerson, make_participant, targets
from demo.participants.seeds import WIZARD_STREAM, child_seed, participant_seed, request_seed
from demo.participants.simulate import simulate
from demo.participants.simulation_config import SimulationConfig
from demo.participants.utterances import CONFIRMATIONS, GIVE_UPS, REJECTIONS
from demo.participants.wizard import SimulatedWizard
from fusion.data.schema import CALIBRATION_COLUMNS, DATAPOINT_COLUMNS, OBJECT_COLUMNS

CFG = SimulationConfig()
RC = CFG.reaction


def rows_until(person, t_stop: float) -> list[dict]:
    """Pull rows while the next one is at or before ``t_stop``."""
    out = []
    while (t := person.next_time()) is not None and t <= t_stop:
        out.append(person.next_row())
    return out


def drain(person) -> list[dict]:
    out = []
    while (row := person.next_row()) is not None:
        out.append(row)
    return out


def silent_after_request(person) -> float:
    """When the person's first utterance has been heard in full."""
    return person.utterances[0]["last_heard"] + 0.5


def twin_of(person, target_id: str) -> str:
    scene = person.scene
    return scene.ids[scene.twins(scene.index[target_id])[0]]


def show_now(person, object_id: str, rows: list[dict], duration: float = 4.0) -> float:
    t = rows[-1]["t"]
    person.show(object_id, t, t + duration)
    return t


def test_seeds_are_numbered_as_spawn_numbers_them():
    root = np.random.SeedSequence(11)
    kids = root.spawn(4)
    for k in range(4):
        assert participant_seed(11, k).generate_state(4).tolist() == kids[k].generate_state(4).tolist()
        grand = np.random.SeedSequence(11).spawn(4)[k].spawn(8)
        assert child_seed(participant_seed(11, k), 3).generate_state(4).tolist() == grand[3].generate_state(4).tolist()
        assert request_seed(11, k, 2).generate_state(4).tolist() == grand[7].generate_state(4).tolist()


def test_make_participant_is_simulates_participant_k():
    ds, truth = simulate(SimulationConfig(participants=3, requests=3), seed=7)
    for k, pid in enumerate(ds.participants):
        person = load_factory("demo.participants.reactive:make_participant")(k, 7)
        assert isinstance(person, Participant) and person.participant_id == pid
        objects = ds.objects_of(pid)
        assert len(person.objects) == len(objects)
        for name, kind, _ in OBJECT_COLUMNS:
            got = [o[name] for o in person.objects]
            assert got == (list(objects[name]) if kind == "str" else pytest.approx(list(objects[name]), abs=0))
        cal, rows = ds.calibration, person.calibration
        sel = cal["participant_id"] == pid
        assert len(rows) == int(sel.sum()) == 3 * 14 * 117
        for name, kind, _ in CALIBRATION_COLUMNS:
            values = [-1 if (kind == "bool" and row[name] == "") else row[name] for row in rows]  # '' = lost
            got = np.array(values, dtype=object if kind == "str" else float)
            want = cal[name][sel]
            assert np.array_equal(got, want.astype(got.dtype), equal_nan=kind != "str"), name
        assert targets(k, 7, 3) == [r["target_id"] for r in truth["participants"][pid]["requests"]]


def test_a_right_preview_is_confirmed_and_the_request_ends():
    person = make_participant(2, 0)
    target = person.targets(1)[0]
    person.start(0, target)
    rows = rows_until(person, silent_after_request(person))
    shown_at = show_now(person, target, rows)
    rest = drain(person)
    assert person.next_row() is None and person.outcome == "confirmed"
    reaction = person.last_reaction
    assert reaction["right"] and reaction["then"] == "confirmed"
    assert reaction["said"] in CONFIRMATIONS and reaction["said_at"] > shown_at
    assert "yes" in rest[-1]["speech_text"].split() and rest[-1]["t"] == person.end
    # the hypothesis holds every word said and recognised by the end, the request's cut by the preview included
    tl = person.timeline()
    heard = [w.text for w, at in zip(tl.words, tl.recognised) if not math.isnan(at) and at <= person.end]
    assert len(rest[-1]["speech_text"].split()) == len(heard) and len(heard) >= len(person.utterances[0]["text"].split()) - 2
    assert all(r["wizard_guess_id"] == target for r in rest)
    # the person looks at the previewed block from the look onset until they have said "yes ..."
    truth = person.truth()
    look = [e for e in truth["events"] if e["role"] == "preview"]
    assert len(look) == 1 and look[0]["object_id"] == target
    assert shown_at < look[0]["onset"] < reaction["said_at"]
    yes_end = next(w[2] for w in truth["words"] if w[1] >= reaction["said_at"])  # the word "yes"
    assert min(yes_end + RC.look_hold[0], person.end - 0.05) - 1e-3 <= look[0]["end"] <= yes_end + RC.look_hold[1] + 1e-3
    assert reaction["said_at"] >= look[0]["onset"] + RC.speech_after_look - 1e-3
    assert _head_on(person, rest, look[0]["onset"] + 0.15, look[0]["end"] - 0.05, target) > 0.9


def _head_on(person, rows, t0, t1, object_id) -> float:
    """Share of rows in [t0, t1] whose head ray lands nearest ``object_id`` (the person's bias and gain undone)."""
    p = person.person
    xyz = person.scene.xyz
    hits = []
    for r in rows:
        if not (t0 <= r["t"] <= t1) or math.isnan(r["head_yaw"]):
            continue
        yaw, pitch = r["head_yaw"], r["head_pitch"]
        d = np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), -math.sin(pitch)])
        head = np.array([r["head_x"], r["head_y"], r["head_z"]])
        s = (xyz[0, 2] - head[2]) / d[2]
        hit = (head[:2] + s * d[:2] - np.asarray(p.head_bias)) / p.head_gain
        hits.append(person.scene.ids[int(np.argmin(np.hypot(*(xyz[:, :2] - hit).T)))] == object_id)
    assert hits, "no rows in the window"
    return float(np.mean(hits))


def _clarified_requests(n_people=4, n_requests=6):
    """Each request: a wrong preview (the target's twin) once the person has
    said their request, then the right one once they have clarified."""
    truths = []
    for k in range(n_people):
        person = make_participant(k, 1)
        for r, target in enumerate(person.targets(n_requests)):
            person.start(r, target)
            rows = rows_until(person, silent_after_request(person))
            show_now(person, twin_of(person, target), rows)
            clar = None
            while clar is None or rows[-1]["t"] < clar["last_heard"] + 0.5:
                rows.append(person.next_row())
                clar = next((u for u in person.utterances if u["kind"] == "clarification"), None)
            show_now(person, target, rows)
            drain(person)
            truths.append((person.person, person.truth(), person.reactions))
    return truths


def test_a_wrong_preview_is_rejected_and_clarified_with_the_patterns():
    truths = _clarified_requests()
    offsets = {"P2": [], "P3": []}
    for person, truth, reactions in truths:
        wrong, right = reactions
        for r in reactions:  # the person speaks only once they have looked at the preview
            assert r["said_at"] >= r["look_onset"] + RC.speech_after_look - 1e-3
        assert not wrong["right"] and wrong["then"] == "clarified" and wrong["said"] in REJECTIONS
        assert right["right"] and truth["outcome"] == "confirmed"
        rejected = [e for e in truth["events"] if e["role"] == "rejected"]
        assert len(rejected) == 1 and rejected[0]["object_id"] == wrong["object_id"]
        assert wrong["start"] < rejected[0]["onset"] < wrong["said_at"]
        no_end = next(w[2] for w in truth["words"] if w[1] >= wrong["said_at"])  # the word "no" (or "nope")
        assert rejected[0]["end"] <= no_end + RC.look_hold[1] + 1e-3  # looked at until it is rejected
        clar = next(u for u in truth["utterances"] if u["kind"] == "clarification")
        assert clar["text"].startswith(wrong["said"])
        for inst in truth["patterns"]:
            if inst["round"] == 1 and inst["pattern"] in offsets and inst["head_event"] >= 0 and inst["head_owner"]:
                ev = truth["events"][inst["head_event"]]
                assert ev["intended"] and ev["object_id"] == truth["target_id"]
                offsets[inst["pattern"]].append(inst["head_lag"] - person.lags[f"{inst['pattern']}_head"])
    # the clarification's fixations are time-locked to its words by the person's lags (jitter sd 0.15 s)
    for pattern, x in offsets.items():
        x = np.array(x)
        assert len(x) >= 8, pattern
        assert abs(np.mean(x)) < 4 * 0.15 / np.sqrt(len(x)) + 0.02, (pattern, np.mean(x))
        assert np.median(np.abs(x)) < 0.2


def test_gives_up_after_the_documented_number_of_wrong_previews():
    person = make_participant(4, 0)
    target = person.targets(1)[0]
    person.start(0, target)
    wrong = [o for o in person.scene.ids if o != target]
    rows = rows_until(person, silent_after_request(person))
    shown = 0
    while person.outcome is None:
        show_now(person, wrong[shown], rows)
        shown += 1
        # let the person answer: pull rows until their answer has been heard
        answered = person.utterances[-1]["last_heard"] + 0.3
        while rows[-1]["t"] < answered and (row := person.next_row()) is not None:
            rows.append(row)
    assert person.outcome == "gave_up" and shown == RC.give_up_wrong
    assert [r["then"] for r in person.reactions] == ["clarified"] * (RC.give_up_wrong - 1) + ["gave_up"]
    last = person.utterances[-1]
    assert last["kind"] == "give_up" and any(last["text"].endswith(g) for g in GIVE_UPS)
    rest = drain(person)
    assert person.next_row() is None and (rest or rows)[-1]["t"] == person.end


def test_waiting_person_repeats_then_gives_up_after_the_documented_time():
    person = make_participant(1, 3)
    person.start(0, person.targets(1)[0])
    rows = drain(person)  # the robot never shows anything
    kinds = [u["kind"] for u in person.utterances]
    assert kinds[0] == "request" and kinds[-1] == "give_up" and set(kinds[1:-1]) == {"repeat"}
    for a, b in zip(person.utterances, person.utterances[1:]):
        assert b["start"] == pytest.approx(a["end"] + RC.repeat_after, abs=2e-3)  # a repeat after each wait
    assert person.utterances[-2]["start"] < RC.give_up_after <= person.utterances[-1]["start"]
    assert person.outcome == "gave_up" and rows[-1]["t"] == person.end
    # the forced-decision rule of the robot falls due before the person repeats
    clock = SilenceClock()
    due = None
    for r in rows:
        clock.observe(r["t"], r)
        if clock.due(r["t"]):
            due = r["t"]
            break
    assert due is not None
    assert person.utterances[0]["end"] + RC.forced_after <= due < person.utterances[1]["start"]


def _scripted(person, request_id: int):
    """The simulated wizard driving a live person through request ``request_id``
    of the study by the protocol: it shows its guess before the first row after
    its guess time."""
    target_id = person.targets(request_id + 1)[request_id]
    seq = person.request_seed(request_id)
    wizard = SimulatedWizard(np.random.default_rng(child_seed(seq, WIZARD_STREAM)), person.scene, target_id,
                             person.config.wizard)
    person.start(request_id, target_id)
    rows = []
    while True:
        t_next = person.next_time()
        at = wizard.guess_time(person.utterances)
        if at is not None and person.outcome is None and (t_next is None or at <= t_next):
            person.show(wizard.guess(person.utterances, at), at, at + wizard.cfg.preview_s)
            continue
        if t_next is None:
            return person, rows
        rows.append(person.next_row())


@pytest.mark.parametrize("index, seed", [(0, 0), (5, 2), (11, 4)])
def test_the_live_person_behaves_as_in_the_recording(index, seed):
    n = 8
    cfg = SimulationConfig(participants=index + 1, requests=n)
    _, truth = simulate(cfg, seed=seed)
    recorded = truth["participants"][f"p{index + 1:02d}"]["requests"]
    event, hz60 = ReactivePerson(index, seed, cfg), ReactivePerson(index, seed, cfg.with_(sampling=60))
    for k in range(n):
        live_event, _ = _scripted(event, k)
        live_60, rows_60 = _scripted(hz60, k)
        # one behaviour, whatever the sampling and whether rows were pulled
        assert live_event.truth() == recorded[k] == live_60.truth(), k
        t60 = np.array([r["t"] for r in rows_60])
        assert np.allclose(np.diff(t60)[:-1], 1 / 60, atol=1e-4) and t60[-1] == live_60.end


def test_same_seed_same_rows_and_time_order():
    def run(seed):
        person = make_participant(3, seed)
        target = person.targets(1)[0]
        person.start(0, target)
        rows = rows_until(person, silent_after_request(person))
        show_now(person, twin_of(person, target), rows)
        rows += rows_until(person, rows[-1]["t"] + 6.0)
        show_now(person, target, rows)
        return rows + drain(person)

    a, b, c = run(5), run(5), run(6)
    assert [list(r) for r in a] == [[name for name, _, _ in DATAPOINT_COLUMNS]] * len(a)
    assert len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    assert not (len(a) == len(c) and all(_same(x, y) for x, y in zip(a, c)))
    t = np.array([r["t"] for r in a])
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)


def _same(x: dict, y: dict) -> bool:
    return all(x[k] == y[k] or (isinstance(x[k], float) and math.isnan(x[k]) and math.isnan(y[k])) for k in x)


def test_show_before_the_last_row_or_out_of_turn_is_refused():
    person = make_participant(0, 0)
    target = person.targets(1)[0]
    with pytest.raises(RuntimeError, match="start"):
        person.show(target, 0.0, 1.0)
    person.start(0, target)
    rows = rows_until(person, 5.0)
    last = rows[-1]["t"]
    with pytest.raises(ValueError, match="before the last row returned"):
        person.show(target, last - 0.01, last + 3)
    with pytest.raises(ValueError, match="no block"):
        person.show("zz", last, last + 3)
    with pytest.raises(ValueError, match="end >= start"):
        person.show(target, last + 1, last)
    person.show(target, last, last + 3)  # at the latest row's t is allowed
    drain(person)
    with pytest.raises(ValueError, match="is over"):
        person.show(target, person.end + 1, person.end + 2)
    with pytest.raises(ValueError, match="no block"):
        person.start(1, "zz")


def test_a_preview_leaves_no_trace_of_what_was_planned_after_it():
    # a live person has planned their repeat before the preview comes, just before it
    # would start; a person shown the same preview without any row pulled never planned it
    for k in range(6):
        live, direct = make_participant(2, k), make_participant(2, k)
        target = live.targets(1)[0]
        live.start(0, target)
        direct.start(0, target)
        at = direct.planned_until - 0.05  # when the repeat would start
        rows_until(live, at)
        assert live.planned_until > direct.planned_until  # the live one has planned the repeat
        for p in (live, direct):
            p.show(twin_of(p, target), at, at + 3.0)
        assert live.truth() == direct.truth()


def test_the_acknowledgement_waits_for_the_look():
    cfg = SimulationConfig()
    quick = cfg.with_(reaction=replace(cfg.reaction, confirm_median=0.2, reject_median=0.2))
    n = 0
    for k in range(5):
        person = ReactivePerson(k, 0, quick)
        for r, target in enumerate(person.targets(3)):
            person.start(r, target)
            rows = rows_until(person, silent_after_request(person))
            show_now(person, twin_of(person, target), rows)
            rows += rows_until(person, rows[-1]["t"] + 2.0)
            show_now(person, target, rows)
            drain(person)
            for reaction in person.reactions:
                assert reaction["said_at"] >= reaction["look_onset"] + quick.reaction.speech_after_look - 1e-3
                n += 1
    assert n >= 25
