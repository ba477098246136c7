"""The replayed demo: a participant's recorded requests through the robot's one request
loop (demo/loop/interactive.py :func:`run_request`), the recording answering as the
evaluation scores it (docs/demo.md).

The recording is the participant (:class:`demo.participants.replay.ReplayParticipant`):
its rows come as recorded, whatever the robot shows, and it answers each preview at
once, "yes" for its target and "no" otherwise, so a wrong guess is excluded at the
commit, as in the evaluation's replay (fusion/filter/replay.py).  The loop's settings
are the paper's protocol (:data:`REPLAYED`): decisions from the first row, no
decision forced by silence, one forced guess at the end of a request without a right
guess.  The robot (:class:`demo.loop.interactive_robot.Robot`) renders every preview,
makes a clip and executes the confirmed pick in physics.  The timeline takes each
commit's cost from the pick's plan (planned once per scene and cached, so reruns
agree), and its planning time is the measured one unless ``planning_time_s`` fixes it.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from demo.loop.commit_policy import ThresholdPolicy
from demo.loop.interactive import InteractConfig, RequestOutcome, run_request
from demo.loop.interactive_robot import RenderConfig, Robot
from demo.loop.robot_cost import ScenePicks
from demo.participants.replay import ReplayParticipant

# The paper's protocol in the one loop: decisions from the first row, none forced by
# silence, one forced guess at the end of the request.
REPLAYED = InteractConfig(forced_after_s=None, after_onset=False, forced_at_end=True)


@dataclass
class SessionResult:
    """A demo session: ``requests`` in the order run, the robot's settings ``config``."""

    participant_id: str
    model: str
    requests: list[RequestOutcome]
    out: Path
    config: RenderConfig
    meta: dict = field(default_factory=dict)

    @property
    def clips(self) -> list[str]:
        return [r.clip for r in self.requests if r.clip]


def select_requests(dataset, participant_id: str, requests=3) -> list[int]:
    """Dataset request indices of ``participant_id``: the first ``requests`` (int),
    the given request ids (a sequence), or all of them (None), in the order performed."""
    idx = [int(k) for k in dataset.requests.of_participant(participant_id)]
    if not idx:
        raise ValueError(f"participant {participant_id!r} has no requests")
    if requests is None:
        return idx
    if isinstance(requests, (int, np.integer)):
        if requests < 1:
            raise ValueError(f"requests must be >= 1, got {requests}")
        return idx[: int(requests)]
    by_id = {int(dataset.requests.request_id[k]): k for k in idx}
    missing = [r for r in requests if int(r) not in by_id]
    if missing:
        raise ValueError(f"participant {participant_id!r} has no request(s) {missing}; requests: {sorted(by_id)}")
    return [by_id[int(r)] for r in requests]


# What a session writes per participant (and removes from an earlier session in the same folder).
OUTPUT_PATTERNS = ("{pid}_r*_a*_first_person.png", "{pid}_r*_a*_overview.png", "{pid}_r*_a*_plan.npz",
                   "{pid}_r*_clip.mp4", "{pid}_r*_clip.gif")


def _previous_outputs(out: Path, pid: str) -> list[Path]:
    return sorted({f for pat in OUTPUT_PATTERNS for f in out.glob(pat.format(pid=pid)) if f.is_file()})


def run_session(dataset, participant_id: str, belief_filter, out, *, requests=3,
                policy=None, config: RenderConfig = RenderConfig(), loop: InteractConfig = REPLAYED,
                model: str = "", cache: bool = True,
                on_request: Callable[[RequestOutcome], None] | None = None) -> SessionResult:
    """Runs ``participant_id``'s recorded requests (see :func:`select_requests`) through
    the request loop with ``belief_filter`` (a fitted BeliefFilter, e.g. from
    :func:`demo.loop.fitting.fit_filter`), committing by ``policy`` (default: the
    paper's threshold, :class:`ThresholdPolicy`), writing previews, plans and clips
    into ``out`` (files of an earlier session of the same participant there,
    OUTPUT_PATTERNS, are removed first).  ``loop`` holds the planner seed and the
    planning time (``seed``, ``planning_time_s``); ``cache`` keeps the scene's pick
    costs on disk.  ``on_request`` is called with each finished request (progress)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    policy = policy or ThresholdPolicy()
    ks = select_requests(dataset, participant_id, requests)
    for stale in _previous_outputs(out, participant_id):
        stale.unlink()  # a file of an earlier session would disagree with this summary
    person = ReplayParticipant(dataset, participant_id)
    order = [int(j) for j in dataset.requests.of_participant(participant_id)]  # as performed
    results = []
    t0 = time.perf_counter()
    with ScenePicks(person.objects, loop.seed, loop.planning_time_s, cache=cache) as picks:
        robot = Robot(picks, out, config, getattr(policy, "threshold", None))
        try:
            for k in ks:
                t_wall = time.perf_counter()
                before = order.index(int(k)) - 1
                previous = str(dataset.request_rows(order[before]).row(0)["target_id"]) if before >= 0 else None
                target = str(dataset.request_rows(k).row(0)["target_id"])
                res = run_request(person, belief_filter, robot, policy, request_id=int(dataset.requests.request_id[k]),
                                  target_id=target, config=loop, previous_target=previous)
                res.wall_s = time.perf_counter() - t_wall
                results.append(res)
                if on_request is not None:
                    on_request(res)
        finally:
            robot.close()
    meta = {**policy.describe(), "seed": loop.seed, "wall_s": time.perf_counter() - t0, "config": asdict(config),
            "loop": asdict(loop)}
    return SessionResult(participant_id, model, results, out, config, meta)
