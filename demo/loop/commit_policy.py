"""When the robot commits to a guess in the live loop (docs/interactive.md).

Two rules read the rows only, so they work with any participant:

- :class:`SilenceClock`, the *forced* decision: the robot must guess once the
  person has nothing more to say, i.e. has been silent (no row with ``speaking``
  = 1, no change of ``speech_text``) for ``forced_after_s`` after having said
  something.
- a *voluntary* decision, from the belief: :class:`ThresholdPolicy` (the
  paper's: the top belief reaches a threshold) or
  :class:`~demo.loop.cost_policy.CostPolicy` (what a wrong guess costs against
  what waiting costs).

A policy's ``commit(top, belief, silent_s, busy_s, rejected)`` says whether to
commit to the candidate with the highest belief now: ``belief`` is its
probability, ``silent_s`` how long the person has been silent, ``busy_s`` what
committing to it would cost the robot before the person can answer (planning +
preview; NaN unless the policy sets ``needs_cost``), ``rejected`` how many of the
request's previews the person has rejected so far.
"""
from __future__ import annotations

import math

from demo.participants.simulation_config import SimulationConfig
from fusion.config import DEFAULT_THRESHOLD, check_threshold
from fusion.data.schema import row_flag

# The robot's forced-decision rule waits this long after the person's last sound:
# the wizard's median deliberation in the simulated study, shorter than the time a
# waiting person lets pass before repeating the request (docs/simulator.md,
# reaction.forced_after: one value for the simulator and the robot).
FORCED_AFTER_S = SimulationConfig().reaction.forced_after


class SilenceClock:
    """The forced decision: due once the person has said something and then been
    silent for ``forced_after_s`` (None: never).  ``observe(t, row)`` per row,
    ``silent_s(t)`` the silence so far (infinite before the first word)."""

    def __init__(self, forced_after_s: float | None = FORCED_AFTER_S):
        if forced_after_s is not None and not forced_after_s > 0:
            raise ValueError(f"forced_after_s must be > 0 or None, got {forced_after_s!r}")
        self.forced_after_s = forced_after_s
        self.reset()

    def reset(self) -> SilenceClock:
        self.last_sound_: float | None = None
        self.text_ = ""
        return self

    def observe(self, t: float, row) -> None:
        text = row["speech_text"]
        if text != self.text_ or row_flag(row["speaking"]):
            self.text_ = text
            if text or row_flag(row["speaking"]):
                self.last_sound_ = t

    def silent_s(self, t: float) -> float:
        return math.inf if self.last_sound_ is None else t - self.last_sound_

    def due(self, t: float) -> bool:
        return (self.forced_after_s is not None and self.last_sound_ is not None
                and t - self.last_sound_ >= self.forced_after_s)


class ThresholdPolicy:
    """Commit when the top belief reaches ``threshold`` (the paper's rule)."""

    name = "threshold"

    def __init__(self, threshold: float = DEFAULT_THRESHOLD):
        self.threshold = check_threshold(threshold, "ThresholdPolicy.threshold")

    def commit(self, top: int, belief: float, silent_s: float, busy_s: float, rejected: int = 0) -> bool:
        return belief >= self.threshold

    def describe(self) -> dict:
        return {"policy": self.name, "threshold": self.threshold}
