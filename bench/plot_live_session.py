"""The picture of a live session in docs/live.md: one simulated person (bench/live_people.py,
index I) published by the headset stand-in and served by the live robot, in this process,
on loopback; a LiveObserver collects the beliefs, guesses and the handover.

    LSLAPICFG=lsl_api.cfg PYTHONPATH=. python bench/plot_live_session.py [--index 2] [--out docs/images/live_session.png]
"""
from __future__ import annotations

import argparse
import threading

from bench.live_people import make_participant
from demo.default_data import default_dataset
from demo.live.headset import Headset
from demo.live.robot import PickWorker, RobotEvents
from demo.live.session import LiveObserver, connect, run_session
from demo.loop.commit_policy import ThresholdPolicy
from demo.loop.interactive import InteractConfig, person_calibration
from demo.loop.fitting import fit_models, live_filter
from demo.participants.protocol_checks import person_objects
from fusion.data.reader import read_dataset


class Collect(LiveObserver):
    def __init__(self):
        self.t, self.beliefs, self.ids, self.guesses, self.ends = [], [], [], [], []

    def row(self, request_id, t, row, ids, belief):
        self.t.append(t)
        self.beliefs.append(belief)
        self.ids = ids

    def guess(self, request_id, attempt, preview):
        self.guesses.append(preview)

    def request_end(self, record):
        self.ends.append(record)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--index", type=int, default=2)
    ap.add_argument("--out", default="docs/images/live_session.png")
    args = ap.parse_args()
    person = make_participant(args.index, 0)
    target = person.targets(1)
    headset = Headset(person, say=print)
    th = threading.Thread(target=lambda: headset.wait_for_robot(60, 1.0) and headset.run(target), daemon=True)
    th.start()
    lp = connect(person.participant_id, 20)
    lp.objects = person_objects(lp)
    fitted = fit_models(read_dataset(default_dataset("event")), "tp", cache=True)
    filt = live_filter(lp.objects, fitted, person_calibration(lp), "bf+tp")
    obs = Collect()
    with PickWorker(lp.objects) as worker:
        worker.wait_warm()
        events = RobotEvents(lp.participant_id)
        res = run_session(lp, filt, ThresholdPolicy(0.85), events, worker, model="bf+tp",
                          config=InteractConfig(), observers=[obs])
    lp.close()
    th.join(10)

    import matplotlib  # deferred on purpose: only for the picture
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    b = np.array(obs.beliefs)
    top = np.argsort(-b.max(axis=0))[:5]
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for i in top:
        ax.plot(obs.t, b[:, i], label=obs.ids[i], lw=1.5)
    for p in obs.guesses:
        ax.axvspan(p.start, p.end, color="orange" if not p.correct else "green", alpha=0.2)
        ax.annotate(f"guess {p.object_id}", (p.t, p.belief), fontsize=8)
    rec = res.outcomes[0].record() if res.outcomes else {}
    ax.set_title(f"mrfetch live, {lp.participant_id} request 0: {rec.get('outcome')} {rec.get('handed_over_id')} "
                 f"({rec.get('attempts')} guess(es))", fontsize=10)
    ax.set_xlabel("request time (s)")
    ax.set_ylabel("belief")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}; {rec}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
