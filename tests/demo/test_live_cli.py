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
import numpy as np
import pytest

pytestmark = [pytest.mark.extras,
              pytest.mark.filterwarnings("ignore::fusion.filter.calibration.CalibrationFallbackWarning")]
pytest.importorskip("pylsl")

from demo.cli.main import main  # noqa: E402  (after the importorskip: these need pylsl)
from demo.live import lsl  # noqa: E402
from demo.loop.commit_policy import ThresholdPolicy  # noqa: E402
from demo.loop.cost_policy import fit_cost_policies  # noqa: E402
from demo.loop.interactive import InteractConfig, person_calibration, run_request  # noqa: E402
from demo.loop.interactive_robot import CostedRobot, ScenePicks  # noqa: E402
from demo.loop.session import fit_models, live_filter  # noqa: E402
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
               "--planning-time", PLANNING, "--forced-after", FORCED_AFTER, "--json", str(out), "--quiet", *extra])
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
        rc, doc = _live(env, pid, tmp_path / "live.json", "--record", str(tmp_path / "rec"))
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
