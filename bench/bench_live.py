"""Latency of ``mrfetch live`` (issue 26, point 5), on loopback, in one process.

    LSLAPICFG=lsl_api.cfg PYTHONPATH=. python bench/bench_live.py [--seconds 20] [--png docs/images/live_latency.png]

1. Sample arrival -> updated belief.  A person's side (the headset stand-in, in a
   process of its own) sends
   head at 90 Hz, both hands stamped with the head, and speech (a sample with every
   row, as the stand-in does); the live robot fuses every row through interact's
   request loop with a policy that never commits.  Per row: from the moment the
   reader thread got the row's last sample to the belief after ``filt.step``
   (``arrival``), and from the sample's push (LSL clock) to the belief (``push``,
   LSL's transport included).  Baseline, in the same process: ``filt.step`` alone
   on the same rows; the ratio is arrival p99 / baseline p99.
2. Commit -> published guess.  The same person points at a block, the robot
   commits (forced 0.5 s after the last word, if not voluntary) and the guess goes
   out: from the committing row's arrival to the guess's publication, (a) with the
   scene planned ahead (what ``mrfetch live`` does) and (b) cold, the pick planned
   at the commit (the planner's world already built); for (b) the figure is the
   delay minus the pick's planning time.

Prints the figures and the load average before and after; writes a histogram.
"""
from __future__ import annotations

import argparse
import math
import os
import multiprocessing as mp
import time

import numpy as np

from demo.live import lsl
from demo.live.headset import Headset
from demo.live.robot import PickWorker, RobotEvents
from demo.live.session import connect, run_session
from demo.loop.commit_policy import ThresholdPolicy
from demo.loop.interactive import InteractConfig, person_calibration
from demo.loop.fitting import fit_interactive
from demo.loop.fitting import live_filter
from demo.participants.protocol_checks import person_objects
from demo.participants.simulate import simulate
from demo.participants.simulation_config import SimulationConfig
from demo.view.live import SessionView
from fusion.data.schema import DATAPOINT_COLUMNS

HZ = 90.0
TIP = (-0.45, -0.15, 0.05)
WORDS = "could you give me that one please".split()


class NinetyHzPerson:
    """Rows at 90 Hz for ``seconds``: head pose, the left hand resting, the right
    hand pointing at the target when ``point``; a word every 0.4 s.  A preview is
    answered "yes" 0.3 s after its start and the request ends 0.3 s after its end."""

    def __init__(self, objects, pid, seconds, point):
        self.participant_id, self.objects, self.calibration = pid, objects, []
        self.seconds, self.point = seconds, point

    def start(self, request_id, target_id):
        self.request_id, self.target, self.k, self.end, self.yes_at = request_id, target_id, 0, self.seconds, math.inf

    def next_time(self):
        t = round(self.k / HZ, 6)
        return None if t > self.end else t

    def show(self, object_id, start, end):
        self.yes_at = start + 0.3
        self.end = min(self.end, end + 0.3)

    def next_row(self):
        t = round(self.k / HZ, 6)
        if t > self.end:
            return None
        self.k += 1
        n = min(len(WORDS), int(max(0.0, t - 0.3) / 0.4))
        text = " ".join(WORDS[:n] + (["yes"] if t >= self.yes_at else []))
        row = {name: (math.nan if kind == "float" else "") for name, kind, _ in DATAPOINT_COLUMNS}
        row.update(participant_id=self.participant_id, request_id=self.request_id, t=t, speaking=int(0 < n < 7),
                   speech_text=text, head_x=0.0, head_y=-0.6, head_z=0.45, head_roll=0.0, head_pitch=-0.6,
                   head_yaw=0.1 * math.sin(t), head_fixation=0, left_tip_x=-0.3, left_tip_y=-0.4, left_tip_z=0.0,
                   left_dir_x=0.0, left_dir_y=0.0, left_dir_z=-1.0, left_pointing=0, right_pointing=int(self.point),
                   target_id=self.target, wizard_guess_id="")
        if self.point:  # no head: the pointing alone decides (phase 2)
            row.update(head_x=math.nan, head_y=math.nan, head_z=math.nan, head_roll=math.nan, head_pitch=math.nan,
                       head_yaw=math.nan, head_fixation="")
            tgt = next(o for o in self.objects if o["object_id"] == self.target)
            d = np.array([float(tgt["x"]) - TIP[0], float(tgt["y"]) - TIP[1], -TIP[2]])
            d /= np.linalg.norm(d)
            row.update(right_tip_x=TIP[0], right_tip_y=TIP[1], right_tip_z=TIP[2], right_dir_x=d[0], right_dir_y=d[1],
                       right_dir_z=d[2])
        return row


class Never:
    """A commit policy that never commits (phase 1 measures fusion only)."""

    needs_cost = False

    def commit(self, *args) -> bool:
        return False

    def describe(self) -> dict:
        return {"policy": "never"}


class TimedEvents(RobotEvents):
    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.guess_at: list[float] = []

    def guess(self, *a, **kw):
        super().guess(*a, **kw)
        self.guess_at.append(time.perf_counter())


def _headset(objects, pid, seconds, point, target):
    """The person's side, in a process of its own (as a headset's PC would be)."""
    headset = Headset(NinetyHzPerson(objects, pid, seconds, point), rate=HZ, say=lambda s: None)
    if headset.wait_for_robot(30, 0.5):
        headset.run([target])


def _session(fitted, objects, pid, seconds, point, target, policy, warm, config, view=False):
    side = mp.get_context("spawn").Process(target=_headset, args=(objects, pid, seconds, point, target), daemon=True)
    side.start()
    lp = connect(pid, 20)
    lp.objects = person_objects(lp)
    filt = live_filter(lp.objects, fitted, person_calibration(lp), "bf")
    rows, arrival, push = [], [], []
    # cold: another block planned (the planner's world is built), the target's pick planned at the commit
    other = next(o["object_id"] for o in lp.objects if o["object_id"] != target)
    worker = PickWorker(lp.objects, 0, None, cache=False, warm=[target] if warm else [other])
    worker.wait_warm(120)
    events = TimedEvents(pid, say=lambda s: None)
    commit_rows = []

    def probe(row, belief):
        now = time.perf_counter()
        arrival.append(now - lp.last_arrival)
        push.append(lsl.local_clock() - (lp.request_ts + row["t"]))  # same host: a correction of ~30 µs left out
        rows.append(row)
        commit_rows.append(lp.last_arrival)

    observers = [SessionView(port=0, waypoints=worker.publish_guess, say=lambda s: None)] if view else []
    try:
        result = run_session(lp, filt, policy, events, worker, model="bf", config=config, say=lambda s: None,
                             probe=probe, observers=observers)
        worker.close()
    finally:
        lp.close()
        for o in observers:
            o.close()
    side.join(15)
    return result, rows, np.array(arrival), np.array(push), events, commit_rows, filt, worker


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--png", default="docs/images/live_latency.png")
    ap.add_argument("--view", action="store_true", help="with the browser view attached (mrfetch live --view)")
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}")
    ds, _ = simulate(SimulationConfig(participants=3, requests=6), seed=1)
    fitted = fit_interactive(ds, ["bf"], cache=False)["bf"]
    tab = ds.objects_of(ds.participants[0])
    objects = [{k: v for k, v in tab.row(i).items() if k != "participant_id"} for i in range(len(tab))]
    target = objects[3]["object_id"]

    # 1. arrival -> belief
    res, rows, arrival, push, _, _, filt, _ = _session(fitted, objects, "bench1", args.seconds, False, target,
                                                       Never(), False, InteractConfig(forced_after_s=None),
                                                       view=args.view)
    print(f"browser view attached: {args.view}")
    base = []
    filt.reset()
    for row in rows:
        t0 = time.perf_counter()
        filt.step(row)
        base.append(time.perf_counter() - t0)
    base = np.array(base)
    ms = lambda a, q: float(np.percentile(a, q) * 1000)  # noqa: E731
    ts = np.array([r["t"] for r in rows])
    split = int((np.diff(ts) == 0).sum())
    print(f"rows fused: {len(rows)} in {args.seconds:g} s ({len(rows) / args.seconds:.1f} Hz); rows split from the "
          f"row before (a sample later than the hold): {split}")
    print(f"arrival -> belief: p50 {ms(arrival, 50):.3f} ms, p99 {ms(arrival, 99):.3f} ms, "
          f"max {arrival.max() * 1000:.3f} ms")
    print(f"push (LSL clock) -> belief: p50 {ms(push, 50):.3f} ms, p99 {ms(push, 99):.3f} ms")
    print(f"baseline filt.step alone: p50 {ms(base, 50):.3f} ms, p99 {ms(base, 99):.3f} ms")
    print(f"ratio arrival p99 / step p99: {np.percentile(arrival, 99) / np.percentile(base, 99):.2f}")

    # 2. commit -> guess, warm and cold
    out = {}
    for name, warm in (("warm", True), ("cold", False)):
        res, rows2, _, _, events, arrivals, _, worker = _session(
            fitted, objects, f"bench2{name}", 8.0, True, target, ThresholdPolicy(0.85), warm,
            InteractConfig(forced_after_s=0.5))  # forced, if not voluntary, after the last word
        p = res.outcomes[0].previews[0] if res.outcomes and res.outcomes[0].previews else None
        if p is None or not events.guess_at:
            print(f"commit -> guess ({name}): no commit; {[o.record() for o in res.outcomes]} {res.errors}")
            continue
        delay = events.guess_at[0] - arrivals[p.row]
        out[name] = (delay, p.planning_time_s)
        print(f"commit -> guess ({name}): {delay * 1000:.1f} ms; planning time of the pick "
              f"{p.planning_time_s * 1000:.1f}"
              f" ms; delay - planning {max(0.0, delay - (0 if warm else p.planning_time_s)) * 1000:.1f} ms")
    print(f"load average after: {os.getloadavg()}")

    import matplotlib  # deferred on purpose: only for the picture
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.6))
    bins = np.linspace(0, max(2.5, ms(push, 99.5)), 60)
    ax.hist(arrival * 1000, bins=bins, alpha=0.7, label="sample arrival -> belief")
    ax.hist(push * 1000, bins=bins, alpha=0.5, label="push (LSL clock) -> belief")
    ax.hist(base * 1000, bins=bins, alpha=0.5, label="filt.step alone (baseline)")
    ax.axvline(2.0, color="k", ls="--", lw=1, label="2 ms")
    ax.set_xlabel("ms")
    ax.set_ylabel("rows")
    ax.set_yscale("log")
    ax.set_title(f"mrfetch live: {len(rows)} rows, head 90 Hz + two hands + speech, loopback")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.png, dpi=110)
    print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
