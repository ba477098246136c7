"""Recordings of any participant: a simulated wizard that talks to people through
the :class:`~demo.participants.protocol.Participant` protocol only
(``mrfetch simulate OUT --person-model MODULE:FUNCTION``, docs/simulator.md,
"Recording any participant").

The project's own wizard (:mod:`demo.participants.wizard`) reads a reactive
person's behaviour (their utterances, when each word was recognised, whether
they pointed at the target).  This one reads what a dataset holds: the rows.
Per person (``factory(index, seed)``, checked as ``mrfetch interact`` checks
it) and request:

- the target: :func:`~demo.participants.seeds.study_targets`, the simulated
  study's rule (shuffled passes over the table, never the same block twice in a
  row) on the person's objects list, seeded by (seed, index): the project's
  simulated people get the targets of the default study;
- ``start(request_id, target_id)``, then ``next_row()`` until None, every row
  checked as the dataset reader would (:func:`demo.participants.protocol_checks.check_row`,
  the live loop's rule);
- a round starts at the request's start and at each preview; at the round's
  first recognised speech (the first row whose ``speech_text`` differs from the
  text at the round's start) the wizard draws its deliberation
  (``WizardConfig.deliberation_median/sigma``) and guesses at the first row at
  or after that time plus the deliberation; new recognised words before then
  move the guess to at least ``after_repeat`` after them (it listens first);
- the guess: :func:`~demo.participants.wizard.wizard_guess` (the project
  wizard's rule, ``p_base``, ``p_per_attribute``, ``p_per_round``, ``p_max``,
  ``max_rounds``, ``wrong_weights``) with the attribute words of the round's
  recognised speech counted with the project's vocabulary
  (the table's values and their synonyms, :func:`scene_words`) and ``p_pointed`` applied when a
  hand's pointing flag was set in a row of the round.  The rows cannot say *at
  what* the person pointed without the hand rays and the calibration, so any
  flagged pointing counts (accidental gestures and points at other blocks
  included);
- ``show(guess, t, t + preview_s)`` at that row's t (a row-only wizard cannot
  show between rows); a show the person refuses ends the wizard's guessing in
  that request, as in the live loop.

The rows are written as the person gave them (after the reader's checks), with
``target_id`` set to the request's target and ``wizard_guess_id`` to the last
guess shown at or before the row's t: the rows' own values of these columns are
checked, never used.  No truth.json: a protocol person does not reveal its
behaviour, and what the wizard knows is in the rows.
"""
from __future__ import annotations

import numpy as np

from demo.participants.behaviour import Scene, lognormal
from demo.participants.protocol import load_factory
from demo.participants.protocol_checks import (
    MAX_REQUEST_S,
    ParticipantError,
    check_row,
    make_person,
    person_calibration_table,
    person_objects,
    show_preview,
    where,
    words_after,
)
from demo.participants.seeds import WIZARD_STREAM, child_seed, request_seed, study_targets
from demo.participants.simulation_config import SAMPLING_EVENT, WizardConfig
from demo.participants.wizard import wizard_guess
from fusion.data.dataset import Dataset, Table
from fusion.data.rows import RowStream, row_columns
from fusion.data.schema import CALIBRATION_COLUMNS, DATAPOINT_COLUMNS, OBJECT_COLUMNS, SCHEMA
from fusion.data.writer import write_dataset
from fusion.filter.vocabulary import ATTRIBUTE_KINDS, DEFAULT_VOCABULARY, Vocabulary

def scene_words(objects: list[dict], vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> dict:
    """{word: (value, kind)}: the words that name a colour, shape or size of this table
    (its objects' values and their synonyms, as the keyword classifier reads them)."""
    return vocabulary.lookup({kind: {o[kind] for o in objects} for kind in ATTRIBUTE_KINDS})


def attribute_words(text: str, words: dict) -> int:
    """How many words of ``text`` name a colour, shape or size (``words``: scene_words)."""
    return sum(1 for w in text.split() if w in words)


class ProtocolWizard:
    """One request's wizard, deciding from the rows only (see the module docstring)."""

    def __init__(self, rng: np.random.Generator, scene: Scene, target_id: str, cfg: WizardConfig = WizardConfig()):
        self.rng, self.scene, self.cfg = rng, scene, cfg
        self.target = scene.index[target_id]
        self.words_ = scene_words(scene.rows)
        self.shown: list[tuple[float, int]] = []  # (time, object index)
        self.round_text = ""  # the hypothesis when the round started
        self.text = ""
        self.pointed = False  # a pointing flag was set in this round
        self.guess_at: float | None = None  # None: nothing recognised in this round yet

    def observe(self, row: dict) -> str | None:
        """Feed one checked row; the object id to show at its t, or None."""
        t, text = row["t"], row["speech_text"]
        if row["left_pointing"] == 1 or row["right_pointing"] == 1:
            self.pointed = True
        if text != self.text and text != self.round_text:
            if self.guess_at is None:  # the round's first recognised speech: it deliberates from here
                self.guess_at = t + float(lognormal(self.rng, self.cfg.deliberation_median,
                                                    self.cfg.deliberation_sigma))
            elif t < self.guess_at:  # more words while it deliberates: it listens, then guesses
                self.guess_at = max(self.guess_at, t + self.cfg.after_repeat)
        self.text = text
        if self.guess_at is None or t < self.guess_at:
            return None
        n_attr = attribute_words(words_after(self.round_text, text), self.words_)
        excluded = {j for _, j in self.shown}
        g = wizard_guess(self.rng, self.scene, self.target, excluded, len(self.shown), n_attr, self.pointed, self.cfg)
        return self.scene.ids[g]

    def shown_at(self, t: float, object_id: str) -> None:
        """The guess was shown at ``t``: a new round starts."""
        self.shown.append((t, self.scene.index[object_id]))
        self.round_text, self.guess_at, self.pointed = self.text, None, False


def record_request(person, wizard: ProtocolWizard, request_id: int, target_id: str,
                   max_request_s: float = MAX_REQUEST_S) -> list[dict]:
    """``person`` asks for ``target_id``; ``wizard`` answers from the rows.  Returns
    the checked rows with ``target_id`` and ``wizard_guess_id`` filled by the wizard."""
    person.start(request_id, target_id)
    stream = RowStream(person.participant_id, request_id, wizard.scene.ids)
    rows, refused = [], ""
    while True:
        raw = person.next_row()
        if raw is None:
            break
        row = check_row(stream, person, request_id, raw, max_request_s,
                        f" (after a preview was refused: {refused})" if refused else "")
        rows.append(row)
        guess = None if refused else wizard.observe(row)
        if guess is None:
            continue
        start = row["t"]
        refused = show_preview(person, request_id, start, guess, start, start + wizard.cfg.preview_s)
        if refused:  # the person is ending the request: no more guesses, as in the live loop
            continue
        wizard.shown_at(start, guess)
    if not rows:
        raise ParticipantError(f"{where(person, request_id)}: the request ended before its first row")
    shows = wizard.shown
    k = 0
    for row in rows:
        while k < len(shows) and shows[k][0] <= row["t"]:
            k += 1
        row["target_id"] = target_id
        row["wizard_guess_id"] = wizard.scene.ids[shows[k - 1][1]] if k else ""
    return rows


def record_people(person_model: str, participants: int, requests: int, seed: int = 0, *,
                  calibration: bool = True, wizard: WizardConfig = WizardConfig()) -> Dataset:
    """People 0..participants-1 of the factory ``person_model`` (``MODULE:FUNCTION``,
    seed ``seed``), ``requests`` requests each, recorded by a :class:`ProtocolWizard`.
    ``calibration`` False: no calibration.csv.  ParticipantError (a ValueError)
    naming the participant, request, t and column for a bad row or person."""
    if participants < 1 or requests < 1:
        raise ValueError(f"need at least one participant and one request, got {participants} and {requests}")
    factory = load_factory(person_model)
    objects, datapoints, calib = [], [], []
    for index in range(participants):
        person = make_person(factory, index, seed, person_model)
        table = person_objects(person)
        objects += table
        scene = Scene(table)
        if calibration:
            cal = person_calibration_table(person)
            if cal is not None:
                calib.append(cal)
        for r, target in enumerate(study_targets(scene.ids, requests, seed, index)):
            rng = np.random.default_rng(child_seed(request_seed(seed, index, r), WIZARD_STREAM))
            datapoints += record_request(person, ProtocolWizard(rng, scene, target, wizard), r, target)
    meta = {
        "schema": SCHEMA,
        "description": f"mrfetch simulate --person-model {person_model}: {participants} participants x "
                       f"{requests} requests, seed {seed}, recorded by the protocol wizard",
        "sampling": SAMPLING_EVENT,  # the person's rows come at its own times, not at a rate the wizard knows
        "simulator": {"seed": int(seed), "participants": participants, "requests": requests,
                      "person_model": person_model, "wizard": "protocol"},
    }
    cal_table = None
    if calib:
        cal_table = Table({name: np.concatenate([c[name] for c in calib]) for name, _, _ in CALIBRATION_COLUMNS})
    return Dataset(meta, Table(row_columns(objects, OBJECT_COLUMNS)),
                   Table(row_columns(datapoints, DATAPOINT_COLUMNS)), cal_table)


def record_people_to(folder, person_model: str, participants: int, requests: int, seed: int = 0, *,
                     calibration: bool = True, compress: bool = False, wizard: WizardConfig = WizardConfig()):
    """:func:`record_people`, written all or nothing (:func:`~fusion.data.writer.write_dataset`)."""
    dataset = record_people(person_model, participants, requests, seed, calibration=calibration, wizard=wizard)
    return write_dataset(dataset, folder, compress=compress)

