"""Every parameter of the participant simulator, in frozen dataclasses.

Units: metres, radians, seconds.  "median/sigma" pairs are log-normal
distributions (median exp(mu), sigma of the log).  "Beta(a, b)" pairs give the
population distribution of a person-specific probability.  docs/simulator.md
explains each group and lists every default in a table.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

# Allowed values, as data.
SAMPLING_EVENT = "event"
EVENT_TRIGGERS = ("hypothesis", "speaking_onset", "speaking_offset", "wizard", "fixation_onset",
                  "fixation_offset", "fixation_gap", "pointing", "tracking")


@dataclass(frozen=True)
class SceneConfig:
    n_objects: int = 16  # blocks per participant scene (a multiple of copies, <= 16)
    copies: int = 2  # identical blocks per (colour, shape, size) type (>= 2: every block has a twin)


@dataclass(frozen=True)
class PersonConfig:
    """Population distributions of person-specific parameters (demo.participants.person)."""

    head_position_sd: tuple[float, float, float] = (0.03, 0.04, 0.03)  # seated head around catalog.PARTICIPANT_HEAD
    head_bias_sd: float = 0.03  # per-axis table-plane offset of where the head ray lands
    head_gain_sd: float = 0.08  # gain of the head aim about the table centre, around 1
    head_noise_median: float = 0.010  # per-sample angular noise sd (rad), log-normal over people
    head_noise_sigma: float = 0.3  # spread of the head noise over people (log)
    hand_bias_sd: float = 0.05  # per-axis table-plane offset of the pointing ray, per hand
    hand_gain_sd: float = 0.12  # gain of the pointing aim about the table centre, per hand
    hand_noise_median: float = 0.025  # per-sample finger-direction noise sd (rad)
    hand_noise_sigma: float = 0.3  # spread of the finger noise over people (log)
    p_right_handed: float = 0.88  # share of right-handed people (the dominant hand points)
    dominant_hand_beta: tuple[float, float] = (17.0, 3.0)  # P(point with the dominant hand), mean 0.85
    point_beta: tuple[float, float] = (3.0, 2.0)  # P(point given a deictic phrase), mean 0.6: how often one points
    colour_beta: tuple[float, float] = (2.5, 1.0)  # P(mention colour) per description, mean 0.71
    size_beta: tuple[float, float] = (1.2, 1.5)  # P(mention size), mean 0.44
    shape_beta: tuple[float, float] = (1.2, 1.5)  # P(mention shape), mean 0.44
    p_attribute_avoider: float = 0.15  # share of people who rarely use attributes and point instead
    avoider_attribute_scale: float = 0.25  # an avoider's attribute probabilities are scaled by this
    avoider_lift: float = 0.5  # an avoider's P(deictic), P(point) become lift + (1 - lift) * p
    opener_concentration: float = 0.5  # Dirichlet concentration of a person's opener preferences
    deictic_beta: tuple[float, float] = (2.0, 2.0)  # P(deictic phrase) per description, mean 0.5
    spatial_beta: tuple[float, float] = (1.5, 4.0)  # P(spatial phrase) per description, mean 0.27
    filler_beta: tuple[float, float] = (1.5, 3.0)  # P(hesitation "um"/"uh") per utterance, mean 0.33
    speech_rate_sd: float = 0.15  # person's word-duration scale ~ N(1, sd), clipped to [0.7, 1.4]
    lag_person_sd: float = 0.25  # person offset of every pattern lag around the population mean
    onset_delay_median: float = 3.3  # person's typical speech onset after the target is shown
    onset_delay_sigma: float = 0.35  # spread over people (log)
    onset_jitter_sigma: float = 0.3  # spread of one request's speech onset around the person's (log)
    onset_min: float = 0.8  # nobody starts speaking earlier
    fixation_scale_sigma: float = 0.15  # person's fixation-duration scale, log-normal around 1


@dataclass(frozen=True)
class PatternConfig:
    """The paper's patterns.  A lag is dT = T_speech - T_modality, with T_modality
    the onset of the fixation/pointing and T_speech the start of the word."""

    p1_head_lag: float = 0.45  # P1: intended fixation ~0.45 s before speech onset
    p2_head_lag: float = 0.60  # P2: intended fixation before the deictic word
    p2_point_lag: float = 0.35  # P2: pointing onset before the deictic word
    p3_head_lag: float = 0.15  # P3: intended fixation around the attribute word
    jitter_sd: float = 0.15  # per-event jitter of each lag
    p_p1: float = 0.9  # P(P1 fixation at the request's speech onset)
    p_p1_clarification: float = 0.0  # P(P1-like fixation at the onset of a clarification)
    p_p2_head: float = 0.85  # P(intended fixation with a deictic phrase)
    p_p3: float = 0.7  # P(intended fixation with an attribute word)
    min_onset: float = 0.05  # no intended event starts before this


@dataclass(frozen=True)
class HeadConfig:
    fixation_median: float = 2.2  # fixation duration, the same for intended and distractor fixations
    fixation_sigma: float = 0.45  # (log)
    fixation_min: float = 0.25  # shortest fixation
    gap_median: float = 0.8  # head movement between fixations (head_fixation = 0)
    gap_sigma: float = 0.5  # (log)
    gap_min: float = 0.12  # shortest head movement between two fixations
    refixation_gap: tuple[float, float] = (0.1, 0.2)  # re-fixating the target: the ongoing fixation ends this early
    # where distractor fixations go (normalised weights); 'guess' only while a
    # rejected guess's preview is still shown, 'previous' from the second request on
    distractor_weights: tuple[tuple[str, float], ...] = (
        ("twin", 0.15), ("same_colour", 0.22), ("robot", 0.3), ("previous", 0.08),
        ("guess", 0.16), ("other", 0.27),
    )
    robot_point: tuple[float, float, float] = (0.6, 0.0, 0.4)  # a glance at the robot, in the air
    initial_aim: tuple[float, float, float] = (-0.05, 0.0, 0.0)  # where the head points before its first fixation
    aim_offset_sd: float = 0.006  # per-fixation offset of the aimed point
    drift_amplitude: float = 0.012  # slow angular drift (rad), sum of sinusoids
    drift_period: tuple[float, float] = (4.0, 15.0)  # periods drawn uniformly in this range
    roll_sd: float = 0.02  # head roll: slow drift of this size, small per-sample noise
    sway_amplitude: float = 0.01  # slow head-position sway (m)
    position_noise_sd: float = 0.002  # per-sample head-position noise (m)
    detect_delay: tuple[float, float] = (0.03, 0.12)  # tracker flags a fixation this late (uniform)
    p_missed_fixation: float = 0.04  # fixation the tracker does not flag
    false_fixation_rate: float = 0.05  # per second of head movement: a short spurious flag
    false_fixation_duration: tuple[float, float] = (0.08, 0.3)  # uniform


@dataclass(frozen=True)
class HandConfig:
    pointing_median: float = 1.3  # pointing duration
    pointing_sigma: float = 0.4  # (log)
    pointing_min: float = 0.3  # shortest pointing
    raise_time: float = 0.35  # hand moves from rest to the pointing pose before the flag rises
    repointing_gap: tuple[float, float] = (0.1, 0.2)  # re-pointing at the target: the ongoing pointing ends this early
    accidental_rate_speaking: float = 0.05  # per second of speaking: gesturing that the tracker calls pointing
    accidental_rate_idle: float = 0.008  # per second otherwise
    reach: float = 0.42  # fingertip distance from the shoulder when pointing
    shoulder_offset: tuple[float, float, float] = (0.05, 0.18, -0.25)  # from the head; y mirrored per hand
    rest_tip: tuple[float, float, float] = (-0.45, 0.17, 0.03)  # resting left fingertip; y mirrored for right
    rest_jitter: float = 0.015  # per-request offset of the resting fingertip (m)
    rest_direction_sd: float = 0.5  # resting finger direction: arbitrary, rad around forward-down
    tip_noise_sd: float = 0.003  # per-sample fingertip noise (m)
    p_missed_pointing: float = 0.03  # pointing the tracker does not flag
    accidental_dominant_share: float = 0.65  # share of accidental pointing done by the dominant hand
    p_accidental_on_object: float = 0.5  # accidental pointing at a non-target block, else at a bare table point
    accidental_min_distance: float = 0.08  # a bare table point is at least this far from the target
    rest_drift: float = 0.1  # slow wander of the resting finger direction (unit-vector components)
    rest_drift_rate: float = 0.3  # angular frequency of that wander (rad/s)
    accidental_region: tuple[float, float, float, float] = (-0.25, 0.25, -0.35, 0.35)  # x0, x1, y0, y1 of bare points


@dataclass(frozen=True)
class TrackingConfig:
    head_loss_rate: float = 0.004  # head tracking-loss episodes per second
    head_loss_median: float = 0.5  # episode length (s)
    hand_loss_rate: float = 0.025  # per hand
    hand_loss_median: float = 1.2  # episode length (s)
    loss_sigma: float = 0.6  # spread of episode lengths (log)
    calibration_scale: float = 0.2  # loss rates during calibration are scaled by this


# Synonyms that are in no group of the robot's default keyword table
# (fusion.filter.vocabulary; a test checks), said with SpeechConfig.p_unknown_synonym.
UNKNOWN_SYNONYMS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("red", ("cherry", "rusty")), ("blue", ("sky", "sapphire")), ("green", ("grassy", "mint")),
    ("yellow", ("mustard", "sunny")), ("brick", ("bar", "slab")), ("cube", ("dice", "chunk")),
    ("cylinder", ("barrel", "drum")), ("small", ("teeny", "wee")), ("large", ("chunky", "jumbo")),
)


@dataclass(frozen=True)
class SpeechConfig:
    word_base: float = 0.13  # word duration = rate * (base + per_char * letters) * jitter
    word_per_char: float = 0.045  # seconds per letter
    word_jitter_sigma: float = 0.15  # per-word duration jitter (log)
    word_gap: tuple[float, float] = (0.02, 0.10)  # silence between words inside a phrase (speaking stays 1)
    pause_median: float = 0.8  # pause between phrases (speaking = 0)
    pause_sigma: float = 0.4  # (log)
    latency: tuple[float, float] = (0.3, 0.8)  # recogniser latency after the word ends, uniform
    p_canonical: float = 0.7  # an attribute is said in its catalogue word, else a synonym (utterances.SPOKEN_SYNONYMS)
    p_unknown_synonym: float = 0.0  # an attribute is said with an out-of-table synonym (unknown_synonyms) instead
    unknown_synonyms: tuple[tuple[str, tuple[str, ...]], ...] = UNKNOWN_SYNONYMS  # value -> words the robot lacks
    p_deictic_same_phrase: float = 0.5  # "the red block this one" without a pause, else a separate phrase
    first_attribute_scale: float = 0.55  # P(mention) of each attribute in a request's first utterance is scaled by this
    clarification_attribute_boost: float = 1.6  # P(mention) becomes 1 - (1 - p) ** boost in clarifications
    clarification_deictic_boost: float = 1.3  # P(deictic) is multiplied by this in clarifications
    p_substitute: float = 0.07  # a word is shown as a sound-alike (speech.CONFUSIONS) or a function word
    p_delete: float = 0.04  # a word never appears in the hypothesis (no update)
    p_revise: float = 0.6  # a substituted word is corrected at the next hypothesis update
    spatial_share: float = 0.0  # share of rounds with a spatial phrase true of the target (0: today's unrelated ones)
    p_relative_spatial: float = 0.5  # such a phrase is relative ("the left one" of those named), else absolute
    p_wrong_side: float = 0.1  # ... and names the opposite side ("left" for right, "near" for far)


@dataclass(frozen=True)
class ReactionConfig:
    """How a person reacts to the robot's previews and to waiting (demo.participants.reactive)."""

    look_median: float = 0.35  # a preview starts: the person looks at the previewed block this long after
    look_sigma: float = 0.3  # (log)
    look_hold: tuple[float, float] = (0.1, 0.3)  # the look ends this long after the acknowledging "yes" or "no"
    confirm_median: float = 1.0  # a right preview: "yes ..." starts this long after the preview starts
    confirm_sigma: float = 0.25  # (log)
    reject_median: float = 1.0  # a wrong preview: "no ..." starts this long after the preview starts
    reject_sigma: float = 0.35  # (log)
    speech_after_look: float = 0.2  # the acknowledgement starts at least this long after the look's onset
    end_delay: tuple[float, float] = (0.2, 0.6)  # the request ends this long after "yes" (or "never mind") is recognised
    repeat_after: float = 20.0  # no preview this long after their last word: the person repeats or clarifies
    give_up_wrong: int = 8  # the person gives up at this wrong preview ...
    give_up_after: float = 180.0  # ... or when a repeat or a clarification would start after this much request time
    forced_after: float = 15.0  # the robot's rule: forced decision once the person has been silent this long
    # How answers are heard.  The recorded study (mrfetch simulate, calibrated on BF) hears
    # "yes" and "never mind" exactly; the people the robot meets live (LIVE_REACTION,
    # reactive.make_participant) are heard like any speech, and answer late at times.
    exact_endings: bool = True  # confirmations and give-ups are recognised without error
    repeat_unheard: tuple[float, float] = (1.0, 2.5)  # a "yes" nothing of which was recognised is said again this long after
    max_repeats: int = 3  # ... at most this many times; then the person ends the request all the same
    p_late_answer: float = 0.0  # a preview is answered only after it ends (no draw at all when 0)
    late_answer_after: tuple[float, float] = (0.5, 4.0)  # ... this long after its end, uniform


# The people ``mrfetch interact`` meets: their answers are heard like any speech
# (misrecognised words, a "yes" said again when nothing of it was recognised), and one
# preview in ten is answered late, after it ends (docs/simulator.md, "Answers").
LIVE_REACTION = ReactionConfig(exact_endings=False, p_late_answer=0.1)


@dataclass(frozen=True)
class WizardConfig:
    deliberation_median: float = 15.0  # wizard guesses this long after the utterance's last hypothesis
    deliberation_sigma: float = 0.45  # (log)
    after_repeat: float = 0.5  # a repeat heard while deliberating: the guess comes this long after its last word
    preview_s: float = 7.5  # the robot's preview motion shown with a guess (show's end - start)
    p_base: float = 0.4  # P(correct guess) from speech and head alone
    p_per_attribute: float = 0.05  # per attribute mentioned in the round
    p_pointed: float = 0.25  # the person pointed at the target in this round
    p_per_round: float = 0.08  # clarifications help
    p_max: float = 0.95
    max_rounds: int = 8  # the guess at this round is always right
    wrong_weights: tuple[tuple[str, float], ...] = (("twin", 0.6), ("same_colour", 0.25), ("other", 0.15))


@dataclass(frozen=True)
class CalibrationRoutineConfig:
    """The calibration routine the simulated people perform (calibration.csv): the points
    they look and point at, for how long."""
    # 14 known table points (x, y): rows of 5, 4 and 5 across the workspace
    points: tuple[tuple[float, float], ...] = (
        (-0.22, -0.30), (-0.22, -0.15), (-0.22, 0.0), (-0.22, 0.15), (-0.22, 0.30),
        (0.0, -0.225), (0.0, -0.075), (0.0, 0.075), (0.0, 0.225),
        (0.22, -0.30), (0.22, -0.15), (0.22, 0.0), (0.22, 0.15), (0.22, 0.30),
    )
    point_duration: float = 1.95  # each point is shown this long (the paper: 1950 ms)
    rate: float = 60.0  # rows per second
    settle: tuple[float, float] = (0.3, 0.7)  # time to settle on a point (uniform per point)
    modalities: tuple[str, ...] = ("head", "left", "right")  # one session each


@dataclass(frozen=True)
class SamplingConfig:
    # event sampling takes a snapshot of every sensor at each of these events
    event_triggers: tuple[str, ...] = ("hypothesis", "speaking_onset", "wizard", "fixation_onset", "fixation_gap",
                                       "pointing")
    time_decimals: int = 4  # stored precision of t
    angle_decimals: int = 5  # head_roll, head_pitch, head_yaw
    position_decimals: int = 4  # head_*, *_tip_*, object and calibration-point coordinates
    direction_decimals: int = 4  # *_dir_*


@dataclass(frozen=True)
class SimulationConfig:
    participants: int = 30  # simulated people
    requests: int = 20  # fetching requests per person
    sampling: str | float = SAMPLING_EVENT  # "event" or a rate in Hz
    timing_link: bool = True  # False: intended events placed independently of speech (null check)
    calibration: bool = True  # write calibration.csv
    scene: SceneConfig = field(default_factory=SceneConfig)
    person: PersonConfig = field(default_factory=PersonConfig)
    patterns: PatternConfig = field(default_factory=PatternConfig)
    head: HeadConfig = field(default_factory=HeadConfig)
    hands: HandConfig = field(default_factory=HandConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    speech: SpeechConfig = field(default_factory=SpeechConfig)
    reaction: ReactionConfig = field(default_factory=ReactionConfig)
    wizard: WizardConfig = field(default_factory=WizardConfig)
    calib: CalibrationRoutineConfig = field(default_factory=CalibrationRoutineConfig)
    output: SamplingConfig = field(default_factory=SamplingConfig)

    def __post_init__(self):
        problems = []
        if self.participants < 1:
            problems.append(f"participants must be >= 1, got {self.participants}")
        if self.requests < 1:
            problems.append(f"requests must be >= 1, got {self.requests}")
        if self.sampling != SAMPLING_EVENT:
            if isinstance(self.sampling, bool) or not isinstance(self.sampling, (int, float)) or not self.sampling > 0:
                problems.append(f"sampling must be {SAMPLING_EVENT!r} or a positive rate in Hz, got {self.sampling!r}")
        unknown = set(self.output.event_triggers) - set(EVENT_TRIGGERS)
        if unknown:
            problems.append(f"unknown event triggers {sorted(unknown)}; choose from {EVENT_TRIGGERS}")
        if not 0.0 <= self.speech.p_unknown_synonym <= 1.0:
            problems.append(f"speech.p_unknown_synonym must be in [0, 1], got {self.speech.p_unknown_synonym!r}")
        for name in ("spatial_share", "p_relative_spatial", "p_wrong_side"):
            if not 0.0 <= getattr(self.speech, name) <= 1.0:
                problems.append(f"speech.{name} must be in [0, 1], got {getattr(self.speech, name)!r}")
        if not 0.0 <= self.speech.first_attribute_scale <= 1.0:
            problems.append(f"speech.first_attribute_scale must be in [0, 1], got {self.speech.first_attribute_scale!r}")
        if self.reaction.give_up_wrong < 1:
            problems.append(f"reaction.give_up_wrong must be >= 1, got {self.reaction.give_up_wrong!r}")
        if self.scene.copies < 2:
            problems.append("scene.copies must be >= 2: every block needs a twin")
        if problems:
            raise ValueError("; ".join(problems))

    def with_(self, **changes) -> "SimulationConfig":
        """A copy with some top-level fields changed (dataclasses.replace)."""
        return replace(self, **changes)
