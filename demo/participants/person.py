"""Person-specific parameters: how one simulated participant looks, points,
talks and times the paper's patterns."""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from demo.participants.simulation_config import PatternConfig, PersonConfig
from robot_assets import catalog

# Opening phrases people choose from (each person has their own preferences).
OPENERS: tuple[str, ...] = (
    "please give me", "give me", "can i have", "i want", "i would like",
    "can you give me", "pass me", "could you hand me",
)


@dataclass(frozen=True)
class Person:
    participant_id: str
    head_position: tuple[float, float, float]
    head_bias: tuple[float, float]  # table-plane offset of where the head ray lands
    head_gain: float
    head_noise: float  # rad
    hand_bias: dict  # side -> (bx, by)
    hand_gain: dict  # side -> gain
    hand_noise: float  # rad
    dominant: str  # "left" or "right"
    p_dominant: float
    p_point: float  # P(point | deictic phrase)
    p_colour: float
    p_size: float
    p_shape: float
    p_deictic: float
    p_spatial: float
    p_filler: float
    opener_weights: tuple[float, ...]
    speech_rate: float  # word-duration scale
    onset_delay: float  # typical speech onset after the target is shown
    fixation_scale: float
    lags: dict  # "P1_head", "P2_head", "P2_point", "P3_head" -> person's mean lag (s)

    def to_json(self) -> dict:
        d = asdict(self)
        return _rounded(d)


def _rounded(value, decimals: int = 5):
    if isinstance(value, float):
        return round(value, decimals)
    if isinstance(value, dict):
        return {k: _rounded(v, decimals) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_rounded(v, decimals) for v in value]
    return value


def sample_person(rng: np.random.Generator, participant_id: str, cfg: PersonConfig,
                  patterns: PatternConfig) -> Person:
    """Draw one participant from the population."""
    head = np.asarray(catalog.PARTICIPANT_HEAD) + rng.normal(0.0, cfg.head_position_sd)
    dominant = "right" if rng.random() < cfg.p_right_handed else "left"
    avoid = rng.random() < cfg.p_attribute_avoider
    scale = cfg.avoider_attribute_scale if avoid else 1.0
    p_colour = scale * rng.beta(*cfg.colour_beta)
    p_size = scale * rng.beta(*cfg.size_beta)
    p_shape = scale * rng.beta(*cfg.shape_beta)
    # Attribute avoiders rely on pointing instead.
    p_deictic = rng.beta(*cfg.deictic_beta)
    p_point = rng.beta(*cfg.point_beta)
    if avoid:
        p_deictic = cfg.avoider_lift + (1.0 - cfg.avoider_lift) * p_deictic
        p_point = cfg.avoider_lift + (1.0 - cfg.avoider_lift) * p_point
    lags = {
        "P1_head": patterns.p1_head_lag + rng.normal(0.0, cfg.lag_person_sd),
        "P2_head": patterns.p2_head_lag + rng.normal(0.0, cfg.lag_person_sd),
        "P2_point": patterns.p2_point_lag + rng.normal(0.0, cfg.lag_person_sd),
        "P3_head": patterns.p3_head_lag + rng.normal(0.0, cfg.lag_person_sd),
    }
    opener = rng.dirichlet(np.full(len(OPENERS), cfg.opener_concentration))
    return Person(
        participant_id=participant_id,
        head_position=tuple(float(v) for v in head),
        head_bias=tuple(float(v) for v in rng.normal(0.0, cfg.head_bias_sd, 2)),
        head_gain=float(1.0 + rng.normal(0.0, cfg.head_gain_sd)),
        head_noise=float(cfg.head_noise_median * np.exp(rng.normal(0.0, cfg.head_noise_sigma))),
        hand_bias={s: tuple(float(v) for v in rng.normal(0.0, cfg.hand_bias_sd, 2)) for s in ("left", "right")},
        hand_gain={s: float(1.0 + rng.normal(0.0, cfg.hand_gain_sd)) for s in ("left", "right")},
        hand_noise=float(cfg.hand_noise_median * np.exp(rng.normal(0.0, cfg.hand_noise_sigma))),
        dominant=dominant,
        p_dominant=float(rng.beta(*cfg.dominant_hand_beta)),
        p_point=float(p_point),
        p_colour=float(p_colour),
        p_size=float(p_size),
        p_shape=float(p_shape),
        p_deictic=float(p_deictic),
        p_spatial=float(rng.beta(*cfg.spatial_beta)),
        p_filler=float(rng.beta(*cfg.filler_beta)),
        opener_weights=tuple(float(v) for v in opener),
        speech_rate=float(np.clip(rng.normal(1.0, cfg.speech_rate_sd), 0.7, 1.4)),
        onset_delay=float(cfg.onset_delay_median * np.exp(rng.normal(0.0, cfg.onset_delay_sigma))),
        fixation_scale=float(np.exp(rng.normal(0.0, cfg.fixation_scale_sigma))),
        lags={k: float(v) for k, v in lags.items()},
    )


def distort(person_bias, person_gain: float, xy: np.ndarray) -> np.ndarray:
    """Where a person's aim actually lands for an intended table point:
    g' = g + bias + (gain - 1) * (g - centre), the table centre being the origin."""
    xy = np.asarray(xy, dtype=float)
    return xy + np.asarray(person_bias) + (person_gain - 1.0) * xy
