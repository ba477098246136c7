"""Row times of a request: event sampling (a snapshot at every update of the
speech hypothesis and at the changes named in SamplingConfig.event_triggers,
the paper's way) or fixed-rate sampling at HZ.  Either way the first row is at
t = 0 and the last at the end of the request.  Also the stored precision of
each column."""
from __future__ import annotations

import numpy as np

from demo.participants.behaviour import RequestTimeline
from demo.participants.simulation_config import SAMPLING_EVENT, SamplingConfig
from fusion.data.schema import MISSING_BOOL

_ANGLES = ("head_roll", "head_pitch", "head_yaw")


def trigger_times(tl: RequestTimeline, cfg: SamplingConfig) -> np.ndarray:
    """The times of the configured triggers (without the request's start and end)."""
    parts = [np.zeros(0)]
    trig = set(cfg.event_triggers)
    if "hypothesis" in trig:
        parts.append(tl.hyp_times)
    phrases = np.asarray(tl.phrases, dtype=float).reshape(-1, 2)
    if "speaking_onset" in trig:
        parts.append(phrases[:, 0])
    if "speaking_offset" in trig:
        parts.append(phrases[:, 1])
    if "wizard" in trig:
        parts.append(tl.wizard_times)
    if "fixation_onset" in trig and len(tl.head_flags):
        parts.append(tl.head_flags[:, 0])
    if "fixation_offset" in trig and len(tl.head_flags):
        parts.append(tl.head_flags[:, 1])
    for side in ("left", "right"):
        if "pointing" in trig and len(tl.pointing_flags[side]):
            parts.append(tl.pointing_flags[side].ravel())
        if "tracking" in trig and len(tl.losses[side]):
            parts.append(tl.losses[side].ravel())
    if "tracking" in trig and len(tl.losses["head"]):
        parts.append(tl.losses["head"].ravel())
    return np.unique(np.round(np.concatenate(parts), 3))


def event_times(tl: RequestTimeline, cfg: SamplingConfig) -> np.ndarray:
    t = np.union1d(trigger_times(tl, cfg), [0.0, tl.duration])
    if "fixation_gap" in cfg.event_triggers and len(tl.head_flags) > 1:
        t = np.union1d(t, _hidden_falls(t, tl.head_flags))
    return t[(t >= 0.0) & (t <= tl.duration)]


def _hidden_falls(t: np.ndarray, flags: np.ndarray) -> np.ndarray:
    """Falls of the head_fixation flag followed by a rise with no row in
    between: without a row there, two fixations (a re-fixation of the same
    object, or a fixation after a quick head turn) would read as one run."""
    fall, rise = np.round(flags[:-1, 1], 3), np.round(flags[1:, 0], 3)
    gap = rise > fall
    # the first row at or after the fall: the gap is hidden when it is the rise itself (or later)
    first = np.searchsorted(t, fall, side="left")
    nxt = np.where(first < len(t), t[np.minimum(first, len(t) - 1)], np.inf)
    return fall[gap & (nxt >= rise)]


def fixed_times(duration: float, hz: float) -> np.ndarray:
    n = int(np.floor(duration * hz + 1e-9)) + 1
    t = np.arange(n) / hz
    t = t[t < duration - 1e-9]
    return np.append(t, duration)


def row_times(tl: RequestTimeline, sampling, cfg: SamplingConfig) -> np.ndarray:
    """Every row time of a finished request."""
    if sampling == SAMPLING_EVENT:
        return event_times(tl, cfg)
    return fixed_times(tl.duration, float(sampling))


def live_times(tl: RequestTimeline, sampling, cfg: SamplingConfig, lo: float, hi: float, final: bool) -> np.ndarray:
    """The row times in (lo, hi] of a request still going on; with ``final``
    ``hi`` is its end, which gets the last row."""
    if sampling == SAMPLING_EVENT:
        t = np.union1d(trigger_times(tl, cfg), [0.0] + ([hi] if final else []))
        t = t[t <= hi]
        if "fixation_gap" in cfg.event_triggers and len(tl.head_flags) > 1:
            t = np.union1d(t, _hidden_falls(np.union1d(t, [lo]), tl.head_flags))
    else:
        hz = float(sampling)
        t = np.arange(int(np.floor(hi * hz + 1e-9)) + 1) / hz
        if final:
            t = np.append(t[t < hi - 1e-9], hi)
    return t[(t > lo) & (t <= hi)]


def decimals(name: str, cfg: SamplingConfig) -> int | None:
    """How many decimals a column is stored with (None: as it is)."""
    if name == "t":
        return cfg.time_decimals
    if name in _ANGLES:
        return cfg.angle_decimals
    if "_dir_" in name:
        return cfg.direction_decimals
    if name.startswith(("head_", "left_tip", "right_tip", "point_")) or name in ("x", "y", "z", "yaw"):
        return cfg.position_decimals
    return None


def row_value(value, name: str, kind: str, cfg: SamplingConfig):
    """One field of a row as the protocol hands it out: numbers rounded as
    stored, NaN for a lost float, '' for a lost flag."""
    if kind == "str":
        return str(value)
    if kind == "bool":
        return "" if int(value) == MISSING_BOOL else int(value)
    if kind == "int":
        return int(value)
    d = decimals(name, cfg)
    return float(value) if d is None else round(float(value), d)
