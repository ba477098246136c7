"""How the robot hears the person's answer to a preview (docs/interactive.md, "The
answer"; the spec's "The person's answer", /work/shared/spec/live-v1.md): one rule,
for ``mrfetch interact``, ``mrfetch live`` and the cost policy's reading of the
recordings.

The robot never learns from the study's target whether its guess was right; it
learns it from the person:

- an *explicit answer* first: a participant with an ``answer()`` method (a button,
  an operator: ``feedback`` in ``mrfetch-live/1``) returns "yes" or "no" for the
  preview shown last, None while it has none;
- else *the speech*: the words recognised after a speech onset (``speaking`` rising
  to 1) at or after the preview's start, read with the vocabulary's answer phrases
  (:meth:`fusion.filter.vocabulary.Vocabulary.answer_in`: a rejection wins, then a
  confirmation).  Words of the request that the recogniser shows after the preview
  starts are not an answer: they were said before it.

The answer is *heard* at the first row at which one of them gives "yes" or "no".
Words that hold neither are no answer: the robot listens on.  A preview still
unanswered ``grace_s`` after its end has *no answer* (``overdue``): the robot says
so in the record and waits, as a person would, until the person says something
more (``resumed``); it still takes a late answer, until its next preview.
"""
from __future__ import annotations

import math

from demo.participants.protocol_checks import ParticipantError, where, words_after
from fusion.data.schema import row_flag
from fusion.filter.vocabulary import DEFAULT_VOCABULARY, Vocabulary

ANSWER_GRACE_S = 2.0  # default: a preview not answered this long after its end has no answer
EXPLICIT_ANSWERS = ("yes", "no")
EXPLICIT = "answer()"  # where an answer came from: the participant's explicit answer ...
SPEECH = "speech"  # ... or their words


def explicit_answer(person, request_id=None, t=None) -> str | None:
    """``person.answer()`` where the participant has one: "yes", "no" or None;
    anything else is a ParticipantError naming the participant."""
    ask = getattr(person, "answer", None)
    if ask is None:
        return None
    value = ask()
    if value is None or value in EXPLICIT_ANSWERS:
        return value
    raise ParticipantError(f"{where(person, request_id, t)}: answer() returned {value!r}; expected 'yes', 'no' "
                           "or None (no answer yet)")


class AnswerListener:
    """Listens for the answer to a preview over [start, end]; ``text`` and
    ``speaking`` are the recognised text and the speaking flag at the commit.

    ``observe(t, row, explicit)`` is called at every row after the preview was
    shown (``explicit``: the participant's explicit answer at that row, or None)
    and returns "yes" or "no" at the row where the answer is heard, else None.
    Then ``answer``, ``answer_t``, ``source`` (EXPLICIT or SPEECH) and ``words``
    (the words read) hold it.  ``overdue(t)``: no answer ``grace_s`` after the
    preview's end; ``resumed``: since then the person has said more."""

    def __init__(self, start: float, text: str, speaking: bool, *, end: float = math.inf,
                 vocabulary: Vocabulary = DEFAULT_VOCABULARY, grace_s: float = ANSWER_GRACE_S):
        self.start, self.end = start, end
        self.vocabulary = vocabulary
        self.grace_s = grace_s
        self.text_before = text
        self.was_speaking = speaking
        self.onset = False
        self.heard_text = ""
        self.answer: str | None = None
        self.answer_t = math.nan
        self.source = ""
        self.words = ""
        self.no_answer_t = math.nan  # when the robot noted that no answer came
        self.text_at_deadline: str | None = None
        self.resumed = False

    def observe(self, t: float, row, explicit: str | None = None) -> str | None:
        if self.answer is not None:
            return None
        text, speaking = row["speech_text"], row_flag(row["speaking"])
        if not self.onset:
            if t >= self.start and speaking and not self.was_speaking:
                self.onset = True
            else:
                self.text_before = text
        self.was_speaking = speaking
        heard = None
        if explicit is not None:
            heard, self.source, self.words = explicit, EXPLICIT, explicit
        elif self.onset and text != self.heard_text and text != self.text_before:
            self.heard_text = text
            said = self.said(text)
            heard = self.vocabulary.answer_in(said)
            if heard is not None:
                self.source, self.words = SPEECH, said
        if heard is not None:
            self.answer, self.answer_t = heard, t
            return heard
        if self.text_at_deadline is None and self.overdue(t):
            self.no_answer_t = t
            self.text_at_deadline = text
        elif self.text_at_deadline is not None and text != self.text_at_deadline:
            self.resumed = True
        return None

    def overdue(self, t: float) -> bool:
        """No answer by ``grace_s`` after the preview's end."""
        return self.answer is None and t > self.end + self.grace_s

    @property
    def waiting(self) -> bool:
        """Unanswered, and the robot is not to decide again yet: within the grace
        period, or after it until the person says something more."""
        return self.answer is None and (self.text_at_deadline is None or not self.resumed)

    def said(self, text: str) -> str:
        """The words after the preview's start, from the text now."""
        return words_after(self.text_before, text)
