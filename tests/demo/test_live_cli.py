"""The live commands as a lab runs them, on loopback: ``mrfetch stream`` in a process
of its own (the headset's PC) and ``mrfetch live`` here, through ``main``.  A
recording replayed (``stream --replay``), the previews rendered off the filter's path
(``live --renders``), the cost-aware commit (``live --policy cost``), and a Ctrl-C
while the model is fitted.  Short scripted people: a few seconds a request."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import pytest

pytestmark = [pytest.mark.extras,
              pytest.mark.filterwarnings("ignore::fusion.filter.calibration.CalibrationFallbackWarning")]
pytest.importorskip("pylsl")

from demo.cli.main import main  # noqa: E402  (after the importorskip: these need pylsl)
from demo.live import lsl  # noqa: E402
from demo.live.headset import Headset  # noqa: E402
from demo.loop.cost_policy import fit_cost_policies  # noqa: E402
from demo.loop.interactive import InteractConfig, person_calibration, run_request  # noqa: E402
from demo.loop.interactive_robot import Robot  # noqa: E402
from demo.loop.robot_cost import ScenePicks  # noqa: E402
from demo.loop.fitting import fit_models, live_filter  # noqa: E402
from demo.participants.simulate import simulate  # noqa: E402
from demo.participants.simulation_config import SimulationConfig  # noqa: E402
from fusion.config import FilterConfig  # noqa: E402
from fusion.data import atomic  # noqa: E402
from fusion.data.live_streams import ROBOT, label_rows, live_dataset  # noqa: E402
from fusion.data.reader import read_dataset  # noqa: E402
from fusion.data.writer import write_dataset  # noqa: E402
from tests.demo.scripted_people import PERSON_ID_ENV, REPLAY_ENV, PointingPerson  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
PLANNING = "0.05"  # --planning-time: the robot time counted for a plan (short requests)
FORCED_AFTER = "2"  # --forced-after: the robot decides 2 s after the person stops speaking
HOLD_MS = "250"  # --hold: the shared test machine may be busy, a row's last samples late


@pytest.fixture(scope="module", autouse=True)
def env(tmp_path_factory):
    """Loopback only (lsl_api.cfg with KnownPeers = {127.0.0.1}), a cache of this
    module's own, and the training data that the factories' people sit at."""
    tmp = tmp_path_factory.mktemp("live_cli")
    cfg = tmp / "lsl_api.cfg"
    cfg.write_text("[lab]\nKnownPeers = {127.0.0.1}\n")
    ds, _ = simulate(SimulationConfig(participants=2, requests=4), seed=1)
    write_dataset(ds, tmp / "train")
    new = {"LSLAPICFG": str(cfg), "MRFETCH_CACHE": str(tmp / "cache"), REPLAY_ENV: str(tmp / "train")}
    old = {k: os.environ.get(k) for k in new}
    os.environ.update(new)
    yield {"tmp": tmp, "train": tmp / "train", "dataset": ds}
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def _pid(name: str) -> str:
    """An id no other run on this machine uses (LSL finds streams machine-wide)."""
    return f"{name}-{os.getpid()}"


def _stream(*args, person_id: str | None = None) -> subprocess.Popen:
    """``mrfetch stream ARGS`` in a process of its own; it waits for the robot."""
    env = dict(os.environ)
    if person_id is not None:
        env[PERSON_ID_ENV] = person_id
    return subprocess.Popen([sys.executable, "-m", "demo.cli", "stream", *args, "--wait", "120", "--settle", "1"],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _finish(proc: subprocess.Popen) -> tuple[int, str, str]:
    try:
        out, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return proc.returncode, out, err


def _live(env, pid: str, out: Path, *extra) -> tuple[int, dict]:
    rc = main(["live", str(env["train"]), "--participant", pid, "--model", "bf", "--wait", "60",
               "--planning-time", PLANNING, "--forced-after", FORCED_AFTER, "--hold", HOLD_MS, "--json", str(out), "--quiet", *extra])
    return rc, (json.loads(out.read_text()) if out.exists() else {})


class RobotTap(threading.Thread):
    """Another inlet on the robot's stream (an operator's recorder): every event with
    its LSL timestamp, from the stream's appearance until ``stop``."""

    def __init__(self, pid: str):
        super().__init__(daemon=True)
        self.pid, self.events, self.done = pid, [], threading.Event()
        self.start()

    def run(self) -> None:
        found, missing = lsl.resolve(self.pid, (ROBOT,), 120)
        if missing:
            return
        inlet = lsl.open_inlet(found[ROBOT])
        while not self.done.is_set():
            try:
                sample, ts = inlet.pull_sample(timeout=0.1)
            except lsl.LostError:
                return
            if sample is not None:
                self.events.append((ts, json.loads(sample[0])))

    def stop(self) -> list:
        self.done.set()
        self.join(5)
        return self.events


def test_stream_replay_publishes_the_recorded_person_and_live_hands_over_what_they_asked_for(env, tmp_path):
    """``mrfetch stream --replay DATASET --participant P``: P's recorded rows, as recorded,
    reach the robot (its recording of the session holds them), and P's recorded target
    is handed over (the replayed person answers the preview as a button would)."""
    ds = env["dataset"]
    tab = ds.objects_of(ds.participants[1])
    table = [{k: v for k, v in tab.row(i).items() if k != "participant_id"} for i in range(len(tab))]
    pid, target = _pid("rp"), table[4]["object_id"]
    person = PointingPerson(table, participant_id=pid)  # recorded without a robot: 7 s of rows
    person.start(0, target)
    rows = []
    while (row := person.next_row()) is not None and row["t"] <= 7.0:
        rows.append(row)
    rec = tmp_path / "recorded"
    write_dataset(live_dataset(pid, table, [], label_rows(rows, target, []), "event", source="a test"), rec)
    proc = _stream("--replay", str(rec), "--participant", pid, "--requests", "1")
    try:
        # a plan counted as 1 s: the preview starts after the next row, so the replayed
        # person's "yes" (from the first row at or after the start) comes after the guess
        rc, doc = _live(env, pid, tmp_path / "live.json", "--record", str(tmp_path / "rec"), "--planning-time", "1")
    finally:
        src, out, err = _finish(proc)
    assert src == 0, err
    assert rc == 0 and doc["ended"] == "session_end", doc
    assert [(r["request_id"], r["outcome"], r["handed_over_id"]) for r in doc["per_request"]] == \
        [(0, "handed_over", target)]
    assert f"request 0: asked for {target}, saw 1 guess(es) [{target}], confirmed" in out
    got = read_dataset(tmp_path / "rec")
    assert list(got.objects_of(pid)["object_id"]) == [o["object_id"] for o in table]
    assert len(got.datapoints) == len(rows)
    for i, row in enumerate(rows):
        g = got.datapoints.row(i)
        assert (g["t"], g["speech_text"], g["right_pointing"]) == (row["t"], row["speech_text"], row["right_pointing"])
        assert g["right_tip_x"] == pytest.approx(row["right_tip_x"], nan_ok=True)


def _wall(lsl_ts: float) -> float:
    """An LSL timestamp (this machine's local_clock) as time.time(), to compare with a file's mtime."""
    return lsl_ts + (time.time() - lsl.local_clock())


def test_live_renders_previews_off_the_filter_s_path(env, tmp_path):
    """``mrfetch live --renders DIR``: every guess gets its first-person preview in DIR (a
    real picture of the table), and the guess went out before the picture was
    finished: the filter handed the render to the planner's thread and went on."""
    pid = _pid("rd")
    tap = RobotTap(pid)
    proc = _stream("--person-model", "tests.demo.scripted_people:pointing", "--requests", "2", person_id=pid)
    renders = tmp_path / "renders"
    try:
        rc, doc = _live(env, pid, tmp_path / "live.json", "--renders", str(renders))
    finally:
        src, out, err = _finish(proc)
        events = tap.stop()
    assert src == 0 and rc == 0, err
    assert [r["outcome"] for r in doc["per_request"]] == ["handed_over", "handed_over"]
    guesses = [(ts, e) for ts, e in events if e.get("event") == "guess"]
    assert len(guesses) == 2
    for ts, g in guesses:
        png = renders / f"{pid}_r{g['request_id']}_a{g['attempt']}_first_person.png"
        assert png.is_file(), sorted(p.name for p in renders.iterdir())
        image = cv2.imread(str(png))
        assert image is not None and image.ndim == 3 and min(image.shape[:2]) >= 64
        assert float(image.std()) > 5.0  # a scene, not a blank frame
        assert _wall(ts) < png.stat().st_mtime, "the guess waited for its preview"
    assert not list(renders.glob(".*.tmp*"))  # written atomically, nothing half-written left


def test_live_policy_cost_commits_as_interact_s_loop_with_the_same_cost_policy(env, tmp_path):
    """``mrfetch live --policy cost``: the cost-aware commit learned on DATASET (the
    same CostPolicy as fit_cost_policies gives), and the request run as interact's
    loop runs it with that policy: the same guesses at the same moments."""
    pid = _pid("cp")
    proc = _stream("--person-model", "tests.demo.scripted_people:pointing", "--index", "1", "--requests", "1",
                   person_id=pid)
    try:
        rc, doc = _live(env, pid, tmp_path / "live.json", "--policy", "cost", "--record", str(tmp_path / "rec"))
    finally:
        src, out, err = _finish(proc)
    assert src == 0 and rc == 0, err
    ds = read_dataset(env["train"])
    fitted = fit_models(ds, "bf")
    policy = fit_cost_policies(ds, {"bf": fitted}, FilterConfig(), cache=False)["bf"]
    assert doc["policy"] == json.loads(json.dumps(policy.describe())) and doc["policy"]["policy"] != "threshold"
    (live,) = doc["per_request"]
    # the same person through interact's loop, with the same policy, table and planner
    rec = read_dataset(tmp_path / "rec")
    target = str(rec.datapoints["target_id"][0])
    tab = ds.objects_of(ds.participants[1])
    table = [tab.row(i) for i in range(len(tab))]
    person = PointingPerson(table, participant_id=pid)
    config = InteractConfig(planning_time_s=float(PLANNING), forced_after_s=float(FORCED_AFTER))
    with ScenePicks(person.objects, 0, float(PLANNING), cache=False) as picks:
        filt = live_filter(person.objects, fitted, person_calibration(person), "bf")
        ref = run_request(person, filt, Robot(picks), policy, request_id=0, target_id=target, config=config)
    assert (live["outcome"], live["attempts"], live["handed_over_id"]) == \
        (ref.outcome, len(ref.previews), ref.handed_over_id)
    assert live["time_to_handover"] == pytest.approx(ref.time_to_handover_s, abs=0.3)
    guessed = [g for g in rec.datapoints["wizard_guess_id"] if g]
    assert guessed and guessed[0] == ref.previews[0].object_id


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (Linux /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
    return out


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="finds the fit's worker processes in /proc")
def test_ctrl_c_while_the_model_is_fitted_ends_with_one_line_and_130(env, tmp_path):
    """A Ctrl-C at the terminal (SIGINT to the whole process group: mrfetch live and
    the fit's worker processes) while the model is fitted: exit 130, one line saying
    so, no traceback (from the workers either), no summary, no recording, nothing
    half-written in the cache, and no worker left behind."""
    pid = _pid("cc")
    ds = env["dataset"]
    tab = ds.objects_of(ds.participants[0])
    # the person's streams only: the robot never starts
    person = Headset(PointingPerson([tab.row(i) for i in range(len(tab))], participant_id=pid), say=lambda s: None)
    cache = tmp_path / "cache"
    live = subprocess.Popen(
        [sys.executable, "-m", "demo.cli", "live", str(env["train"]), "--participant", pid, "--model", "bf+tp+oa",
         "--json", str(tmp_path / "live.json"), "--record", str(tmp_path / "rec"), "--wait", "60"],
        cwd=ROOT, env=dict(os.environ, MRFETCH_CACHE=str(cache)), stderr=subprocess.PIPE, text=True,
        start_new_session=True)  # its own process group, as a terminal's foreground job
    lines, workers = [], []
    try:
        for line in live.stderr:
            lines.append(line)
            if line.startswith("fitting "):
                break
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not workers:  # the calibration's workers have started
            workers = [c for c in _children(live.pid)
                       if b"loky" in Path(f"/proc/{c}/cmdline").read_bytes()] if live.poll() is None else []
            time.sleep(0.05)
        time.sleep(0.5)  # (not in the milliseconds while joblib hands a worker that just started its job)
        os.killpg(live.pid, signal.SIGINT)
        _, rest = live.communicate(timeout=60)
    finally:
        if live.poll() is None:
            live.kill()
        del person
    lines += rest.splitlines(keepends=True)
    after = [ln for ln in lines[[ln.startswith("fitting ") for ln in lines].index(True) + 1:]
             if "INFO|" not in ln]  # liblsl's own log lines
    assert live.returncode == 130, "".join(lines)
    assert workers or os.cpu_count() == 1, "the fit had no worker processes to interrupt"
    assert after == ["mrfetch live: interrupted (Ctrl-C); no session, no summary written\n"], "".join(lines)
    assert not (tmp_path / "live.json").exists() and not (tmp_path / "rec").exists()
    left = [p for p in cache.rglob("*") if atomic.parse_temporary(p.name)]
    assert left == []
    time.sleep(1.0)
    assert [w for w in workers if Path(f"/proc/{w}").exists()
            and "Z" not in Path(f"/proc/{w}/stat").read_text().rsplit(")", 1)[1].split()[0]] == []
