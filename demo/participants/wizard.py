"""The simulated wizard of Oz that the recordings come from.

It listens to a reactive person (what they said and when each word was
recognised), deliberates, and shows a guess through the person's ``show``:
``deliberation`` (log-normal) after the last word of the round's first
utterance is recognised, or ``after_repeat`` after a repeat the person started
while it deliberated.  The guess is the target with a probability that grows
with the attributes named in the round, whether the person pointed at the
target and the number of rounds so far; otherwise (among blocks not guessed
yet) the target's twin, a same-colour block or any other.  The guess of round
``max_rounds`` is always right.
"""
from __future__ import annotations

import numpy as np

from demo.participants.behaviour import Scene, choose_weighted, lognormal, pick, rnd
from demo.participants.reactive import SPOKEN, ReactivePerson
from demo.participants.simulation_config import WizardConfig


def wizard_guess(rng, scene: Scene, target: int, excluded: set, round_index: int, n_attr: int, pointed: bool,
                 cfg: WizardConfig) -> int:
    """The index of the wizard's guess in ``round_index`` (0-based)."""
    if round_index + 1 >= cfg.max_rounds:
        return target
    p = cfg.p_base + cfg.p_per_attribute * n_attr + cfg.p_pointed * pointed + cfg.p_per_round * round_index
    if rng.random() < min(p, cfg.p_max):
        return target
    pools = {
        "twin": [j for j in scene.twins(target) if j not in excluded],
        "same_colour": [j for j in scene.same_colour(target) if j not in excluded],
        "other": [j for j in scene.others(target) if j not in excluded],
    }
    weights = {k: w for k, w in cfg.wrong_weights if pools.get(k)}
    if not weights:
        return target
    return pick(rng, pools[choose_weighted(rng, weights)])


class SimulatedWizard:
    """One request's wizard (a fresh one per request)."""

    def __init__(self, rng: np.random.Generator, scene: Scene, target_id: str, cfg: WizardConfig):
        self.rng, self.scene, self.cfg = rng, scene, cfg
        self.target = scene.index[target_id]
        self.shown: list[tuple[float, int]] = []  # (time, object index)
        self.deliberation_: dict[int, float] = {}  # per round, drawn when the round's first utterance is known

    def _round(self, utterances: list[dict]) -> list[dict]:
        since = self.shown[-1][0] if self.shown else -1.0
        return [u for u in utterances if u["kind"] in SPOKEN and u["start"] >= since]

    def guess_time(self, utterances: list[dict]) -> float | None:
        """When it shows its next guess, given what the person has said (None: nothing to go on yet)."""
        said = self._round(utterances)
        if not said:
            return None
        r = len(self.shown)
        if r not in self.deliberation_:
            self.deliberation_[r] = float(lognormal(self.rng, self.cfg.deliberation_median,
                                                    self.cfg.deliberation_sigma))
        t = said[0]["last_heard"] + self.deliberation_[r]
        for u in said[1:]:
            if u["start"] < t:  # the person repeated while it deliberated: it listens, then guesses
                t = max(t, u["last_heard"] + self.cfg.after_repeat)
        return rnd(t)

    def guess(self, utterances: list[dict], at: float) -> str:
        """Its guess at time ``at`` (recorded as shown)."""
        said = [u for u in self._round(utterances) if u["start"] < at]
        n_attr = sum(len(u["attribute_words"]) for u in said)
        pointed = any(u["point"] for u in said)
        excluded = {j for _, j in self.shown}
        g = wizard_guess(self.rng, self.scene, self.target, excluded, len(self.shown), n_attr, pointed, self.cfg)
        self.shown.append((at, g))
        return self.scene.ids[g]


def record_request(person: ReactivePerson, wizard: SimulatedWizard, request_id: int, target_id: str) -> None:
    """Let ``person`` ask for ``target_id`` and ``wizard`` answer, at the level of
    behaviour (no rows are drawn): the wizard shows a guess whenever its time
    comes before the person's next move, until the person confirms or gives up."""
    person.start(request_id, target_id)
    while True:
        at = wizard.guess_time(person.utterances)
        if person.ended:
            if at is None or at >= person.ending_starts:
                return  # confirmed, or gave up before the wizard's next guess
        elif at is None or at > person.planned_until:
            person.extend()  # the person waits longer: they repeat, or give up
            continue
        person.show(wizard.guess(person.utterances, at), at, at + wizard.cfg.preview_s)
