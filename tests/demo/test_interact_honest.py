"""``mrfetch interact`` is honest: nobody is served by models fitted on a recording of
them (leave-one-participant-out by participant_id), and every request's recorded
outcome is the one the person gives of it, for both policies and several
thresholds."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from demo.loop.commit_policy import ThresholdPolicy
from demo.loop.cost_policy import fit_cost_policies_out_of_sample
from demo.loop.interactive import InteractConfig
from demo.loop.interactive_session import run_people
from demo.loop.fitting import PerPerson, fit_out_of_sample, trained_on
from demo.loop.fitting import fit_models
from demo.participants.reactive import ReactivePerson
from demo.participants.simulate import simulate
from demo.participants.simulation_config import LIVE_REACTION, SimulationConfig, SpeechConfig

# The small study has too few events of some patterns to fit their priors, which it says.
pytestmark = pytest.mark.filterwarnings("ignore::fusion.temporal.tp_model.TemporalPriorWarning")
MODELS = ("bf", "bf+tp")


@pytest.fixture(scope="module")
def small():
    ds, _ = simulate(SimulationConfig(participants=5, requests=6), seed=4)
    return ds


def test_nobody_is_served_by_models_fitted_on_them(small):
    """Each served person's models were fitted on the others only (the models' own
    record of their training participants), and equal a fit that leaves them out; a
    person the data does not hold is served by the fit on all."""
    ids = ["p02", "p04", "q01"]
    served = fit_out_of_sample(small, MODELS, ids, cache=False)
    everyone = list(small.participants)
    for pid in ids:
        for m in MODELS:
            assert pid not in trained_on(served.fitted[pid][m])
        assert served.training[pid] == trained_on(served.fitted[pid]["bf+tp"]) == [q for q in everyone if q != pid]
        # the spatial spreads and the speech model (what is compared) of a BF-only fit: the
        # same part of a TPModel, at a seventh of the cost of a "tp" fit
        ref = fit_models(small, "bf", exclude=pid if pid in everyone else None)
        got = served.fitted[pid]["bf+tp"]
        for mod in ("head", "left", "right"):
            np.testing.assert_allclose(got.bf_.precision_[mod], ref.precision_[mod], rtol=1e-9)
        assert got.bf_.unigram_.counts_ == ref.unigram_.counts_


class _Accounting(ReactivePerson):
    """A simulated person (as the default factory makes them) who keeps their own
    account of each request: how it ended and the block they confirmed."""

    accounts: dict = {}

    def start(self, request_id, target_id):
        super().start(request_id, target_id)
        self._rid = (self.participant_id, int(request_id))

    def next_row(self):
        row = super().next_row()
        if row is None:
            confirmed = [r["object_id"] for r in self.reactions if r["then"] == "confirmed"]
            # one entry per model, in the order run_person runs them
            _Accounting.accounts.setdefault(self.policy, {}).setdefault(self._rid, []).append(
                (self.outcome, confirmed, [dict(r) for r in self.reactions]))
        return row


# The live people with a poor recogniser and many late answers: more misheard and
# revised words, more answers past the grace period, for the record to get wrong.
HARD = SimulationConfig(reaction=replace(LIVE_REACTION, p_late_answer=0.5),
                        speech=replace(SpeechConfig(), p_substitute=0.3, p_delete=0.1))


def _factory(policy):
    def make(index, seed):
        p = _Accounting(index, seed, HARD)
        p.policy = policy
        return p
    return make


N_PEOPLE, REQUESTS, PEOPLE_SEED = 2, 4, 9  # people of another seed than the data


@pytest.fixture(scope="module")
def pick_cache(tmp_path_factory):
    """The pick-cost cache in a folder of this module's own: the three policies' runs
    serve the same people's tables, so the later runs reuse the earlier runs' plans
    (the planning time is fixed, so a cached pick gives what a planned one would)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MRFETCH_CACHE", str(tmp_path_factory.mktemp("cache")))
        yield


@pytest.fixture(scope="module")
def served(small):
    served = fit_out_of_sample(small, MODELS, [f"p{i + 1:02d}" for i in range(N_PEOPLE)], cache=False)
    served.cost = fit_cost_policies_out_of_sample(small, served, cache=False)
    return served


@pytest.mark.parametrize("policy", ["threshold 0.3", "threshold 0.85", "cost"])
def test_every_recorded_outcome_is_the_persons_own_account(served, pick_cache, policy):
    """handed_over exactly when the person confirmed, and of the block they confirmed;
    gave_up when they gave up; no yes is ever heard for a block the person did not
    confirm (out-of-sample models; people with a poor recogniser and late answers)."""
    n, requests, seed = N_PEOPLE, REQUESTS, PEOPLE_SEED
    if policy == "cost":
        policies = PerPerson(served.cost)
    else:
        policies = {m: ThresholdPolicy(float(policy.split()[1])) for m in MODELS}
    runs = run_people(_factory(policy), n, seed, served, requests, policies, cache=True,
                      config=InteractConfig(planning_time_s=0.05))
    accounts = _Accounting.accounts[policy]
    checked = 0
    for run in runs:
        for j, m in enumerate(MODELS):
            for o in run.results[m]:
                outcome, confirmed, reactions = accounts[(o.participant_id, o.request_id)][j]
                rec = o.record()
                assert rec["outcome"] == {"confirmed": "handed_over", "gave_up": "gave_up"}[outcome], (rec, reactions)
                if outcome == "confirmed":
                    assert rec["handed_over_id"] == confirmed[-1] == o.target_id
                    assert rec["time_to_handover"] is not None
                else:
                    assert rec["handed_over_id"] is None and rec["time_to_handover"] is None
                # a yes is only ever heard for the block the person said yes to (a block shown
                # again while its yes was still unheard takes that yes)
                said_yes = {r["object_id"] for r in reactions if r["then"] == "confirmed"}
                assert {p.object_id for p in o.previews if p.heard == "yes"} <= said_yes, (o.previews, reactions)
                checked += 1
    assert checked == n * requests * len(MODELS)
