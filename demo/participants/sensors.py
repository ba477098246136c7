"""Sensor signals sampled from a timeline at arbitrary times (vectorised), and
calibration sessions.

Head: during a fixation the facing ray aims at the person-distorted point
g' = g + bias + (gain - 1) g (table centre = origin) plus slow drift and
per-sample noise; between fixations the head turns smoothly (minimum-jerk
profile) to the next fixation.  Hands: the fingertip rests near the table edge
with an arbitrary direction, or, while pointing, sits on the shoulder->aim line
and its direction runs from the tip toward the hand-distorted aim.
"""
from __future__ import annotations

import numpy as np

from demo.participants import behaviour as bh
from demo.participants.person import Person, distort
from demo.participants.simulation_config import SimulationConfig
from fusion.data.head_pose import ray_angles
from fusion.data.schema import MISSING_BOOL


def in_intervals(t: np.ndarray, intervals: np.ndarray) -> np.ndarray:
    """Boolean: t inside one of the sorted, non-overlapping [start, end) intervals."""
    if len(intervals) == 0:
        return np.zeros(len(t), dtype=bool)
    i = np.searchsorted(intervals[:, 0], t, side="right") - 1
    ok = i >= 0
    out = np.zeros(len(t), dtype=bool)
    out[ok] = t[ok] < intervals[i[ok], 1]
    return out


def _smooth(s):
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))  # minimum-jerk position profile


def _drift(t, params):
    amps, per, ph = params
    return np.sin(2 * np.pi * t[:, None] / per[None, :] + ph[None, :]) @ amps


def angles_to(origin: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(yaw, pitch) whose facing ray (cos p cos y, cos p sin y, -sin p) from
    ``origin`` passes through each point."""
    pitch, yaw = ray_angles(np.asarray(points, dtype=float) - np.asarray(origin, dtype=float))
    return np.stack([yaw, pitch], axis=1)


def head_signals(t: np.ndarray, onsets, ends, aim_points, flags, losses, head_position, drift,
                 person: Person, cfg: SimulationConfig, rng: np.random.Generator) -> dict:
    hc = cfg.head
    n = len(t)
    start_angle = angles_to(head_position, np.array([hc.initial_aim]))  # before the first fixation
    ang = np.concatenate([start_angle, angles_to(head_position, aim_points)]) if len(aim_points) else start_angle
    on = np.concatenate([[-1.0], np.asarray(onsets, float)])
    en = np.concatenate([[0.0], np.asarray(ends, float)])
    i = np.searchsorted(on, t, side="right") - 1
    i = np.maximum(i, 0)
    fix = t < en[i]
    nxt = np.minimum(i + 1, len(on) - 1)
    has_next = (i + 1) < len(on)
    span = np.where(has_next, on[nxt] - en[i], 1.0)
    s = np.where(fix | ~has_next, 0.0, _smooth((t - en[i]) / np.maximum(span, 1e-6)))
    yp = ang[i] + (ang[nxt] - ang[i]) * s[:, None]
    yaw = yp[:, 0] + _drift(t, drift["yaw"]) + rng.normal(0.0, person.head_noise, n)
    pitch = yp[:, 1] + _drift(t, drift["pitch"]) + rng.normal(0.0, person.head_noise, n)
    roll = _drift(t, drift["roll"]) + rng.normal(0.0, 0.25 * hc.roll_sd, n)
    pos = np.asarray(head_position)[None, :] + np.stack(
        [_drift(t, drift["sway_x"]), _drift(t, drift["sway_y"]), _drift(t, drift["sway_z"])], axis=1)
    pos = pos + rng.normal(0.0, hc.position_noise_sd, (n, 3))
    fixation = in_intervals(t, flags).astype(np.int8)
    lost = in_intervals(t, losses)
    out = {"head_x": pos[:, 0], "head_y": pos[:, 1], "head_z": pos[:, 2],
           "head_roll": roll, "head_pitch": pitch, "head_yaw": yaw, "head_fixation": fixation}
    return _blank(out, lost)


def hand_signals(t: np.ndarray, side: str, onsets, ends, aim_points, flags, losses, head_position,
                 rest, person: Person, cfg: SimulationConfig, rng: np.random.Generator) -> dict:
    hc = cfg.hands
    n = len(t)
    sign = 1.0 if side == "left" else -1.0
    shoulder = np.asarray(head_position) + np.array(hc.shoulder_offset) * (1.0, sign, 1.0)
    on, en = np.asarray(onsets, float), np.asarray(ends, float)
    rest_tip, rest_dir = rest
    w = np.zeros(n)
    aim = np.zeros((n, 3))
    if len(on):
        aims = np.asarray(aim_points, float)
        raise_t = hc.raise_time
        i = np.searchsorted(on, t, side="right") - 1
        prev_ok = i >= 0
        ip = np.maximum(i, 0)
        nx = i + 1
        next_ok = nx < len(on)
        inx = np.minimum(nx, len(on) - 1)
        inside = prev_ok & (t < en[ip])
        gap = np.where(prev_ok & next_ok, on[inx] - en[ip], np.inf)
        bridge = ~inside & prev_ok & next_ok & (gap < 2 * raise_t)  # stays raised, swings to the next aim
        s_b = _smooth((t - en[ip]) / np.where(np.isfinite(gap), np.maximum(gap, 1e-6), 1.0))
        down = np.where(prev_ok, 1.0 - _smooth((t - en[ip]) / raise_t), 0.0)
        up = np.where(next_ok, _smooth(1.0 - (on[inx] - t) / raise_t), 0.0)
        w = np.where(inside | bridge, 1.0, np.maximum(down, up))
        use_next = ~inside & ~bridge & (up > down)
        aim = np.where(use_next[:, None], aims[inx], aims[ip])
        aim = np.where(bridge[:, None], aims[ip] + (aims[inx] - aims[ip]) * s_b[:, None], aim)
    to_aim = aim - shoulder[None, :]
    to_aim /= np.maximum(np.linalg.norm(to_aim, axis=1, keepdims=True), 1e-9)
    tip_point = shoulder[None, :] + hc.reach * to_aim
    tip = (1.0 - w)[:, None] * rest_tip[None, :] + w[:, None] * tip_point
    tip = tip + rng.normal(0.0, hc.tip_noise_sd, (n, 3))
    rest_d = rest_dir[None, :] + hc.rest_drift * np.stack([np.sin(hc.rest_drift_rate * t + k) for k in range(3)], axis=1)
    d = (1.0 - w)[:, None] * rest_d + w[:, None] * to_aim
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    d = d + rng.normal(0.0, person.hand_noise, (n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pointing = in_intervals(t, flags).astype(np.int8)
    lost = in_intervals(t, losses)
    out = {f"{side}_tip_x": tip[:, 0], f"{side}_tip_y": tip[:, 1], f"{side}_tip_z": tip[:, 2],
           f"{side}_dir_x": d[:, 0], f"{side}_dir_y": d[:, 1], f"{side}_dir_z": d[:, 2],
           f"{side}_pointing": pointing}
    return _blank(out, lost)


def _blank(columns: dict, lost: np.ndarray) -> dict:
    """Empty every field of a modality while it is not tracked."""
    if lost.any():
        for k, v in columns.items():
            v = v.copy()
            v[lost] = MISSING_BOOL if v.dtype == np.int8 else np.nan
            columns[k] = v
    return columns


def hand_aim_points(person: Person, side: str, events) -> np.ndarray:
    pts = np.array([e.aim for e in events], dtype=float).reshape(-1, 3)
    if len(pts):
        pts[:, :2] = distort(person.hand_bias[side], person.hand_gain[side], pts[:, :2])
    return pts


def request_signals(t: np.ndarray, tl: "bh.RequestTimeline", person: Person, cfg: SimulationConfig,
                    rng: np.random.Generator) -> dict:
    """All sensor columns of datapoints.csv at times ``t``."""
    head = tl.head
    cols = head_signals(t, [e.onset for e in head], [e.end for e in head], bh.head_aim_points(person, head),
                        tl.head_flags, tl.losses["head"], tl.head_position, tl.drift, person, cfg, rng)
    for side in ("left", "right"):
        ev = tl.pointing[side]
        cols.update(hand_signals(t, side, [e.onset for e in ev], [e.end for e in ev],
                                 hand_aim_points(person, side, ev), tl.pointing_flags[side], tl.losses[side],
                                 tl.head_position, tl.rest[side], person, cfg, rng))
    return cols


def datapoint_columns(t: np.ndarray, tl: "bh.RequestTimeline", person: Person, cfg: SimulationConfig,
                      rng: np.random.Generator) -> dict:
    """Every datapoints.csv column of one request at times ``t``."""
    cols = request_signals(t, tl, person, cfg, rng)
    n = len(t)
    cols["participant_id"] = np.full(n, tl.participant_id, dtype=object)
    cols["request_id"] = np.full(n, tl.request_id, dtype=np.int64)
    cols["t"] = t
    cols["speaking"] = in_intervals(t, np.asarray(tl.phrases, dtype=float).reshape(-1, 2)).astype(np.int8)
    hyp = np.array([""] + list(tl.hyp_texts), dtype=object)
    cols["speech_text"] = hyp[np.searchsorted(tl.hyp_times, t, side="right")]
    wiz = np.array(tl.wizard_ids, dtype=object)
    cols["wizard_guess_id"] = wiz[np.searchsorted(tl.wizard_times, t, side="right") - 1]
    cols["target_id"] = np.full(n, tl.target_id, dtype=object)
    return cols


def calibration_columns(rng: np.random.Generator, person: Person, cfg: SimulationConfig) -> dict:
    """A participant's calibration.csv: one session per modality of
    ``cfg.calib.modalities``, as concatenated columns."""
    parts = []
    points = np.asarray(cfg.calib.points)
    point_ids = np.array([f"c{i:02d}" for i in range(len(points))], dtype=object)
    for modality in cfg.calib.modalities:
        cols = calibration_session(rng, person, modality, cfg)
        n = len(cols["t"])
        pts = points[cols["point_index"]]
        cols["participant_id"] = np.full(n, person.participant_id, dtype=object)
        cols["modality"] = np.full(n, modality, dtype=object)
        cols["point_id"] = point_ids[cols["point_index"]]
        cols["point_x"], cols["point_y"] = pts[:, 0], pts[:, 1]
        parts.append(cols)
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def calibration_session(rng: np.random.Generator, person: Person, modality: str, cfg: SimulationConfig) -> dict:
    """One calibration session (head, left or right): each known point for
    ``point_duration`` s, rows at ``rate`` Hz with t since the point was shown.
    The person needs a settle time per point (the transient), then holds with
    noise; the head also looks at the point while a hand points at it."""
    cc, tc, hc = cfg.calib, cfg.tracking, cfg.head
    pts = np.asarray(cc.points, dtype=float)
    k = len(pts)
    D = cc.point_duration
    settle = rng.uniform(*cc.settle, k)
    starts = np.arange(k) * D
    onsets = np.round(starts + settle, 3)
    ends = np.round(starts + D, 3)
    ends[-1] = starts[-1] + D
    table = np.column_stack([pts, np.zeros(k)])
    per_point = int(np.floor(D * cc.rate - 1e-9)) + 1
    local = np.arange(per_point) / cc.rate
    local = local[local < D]
    t = (starts[:, None] + local[None, :]).ravel()
    total = k * D
    drift = {
        "yaw": bh.drift_params(rng, 3, hc.drift_amplitude, hc.drift_period),
        "pitch": bh.drift_params(rng, 3, hc.drift_amplitude, hc.drift_period),
        "roll": bh.drift_params(rng, 2, hc.roll_sd, hc.drift_period),
        "sway_x": bh.drift_params(rng, 2, hc.sway_amplitude, hc.drift_period),
        "sway_y": bh.drift_params(rng, 2, hc.sway_amplitude, hc.drift_period),
        "sway_z": bh.drift_params(rng, 2, hc.sway_amplitude * 0.5, hc.drift_period),
    }
    head_pos = np.asarray(person.head_position)
    aim = table.copy()
    aim[:, :2] = distort(person.head_bias, person.head_gain, table[:, :2])
    aim[:, :2] += rng.normal(0.0, hc.aim_offset_sd, (k, 2))
    flags = np.column_stack([onsets + rng.uniform(*hc.detect_delay, k), ends])
    s = tc.calibration_scale
    cols = head_signals(t, onsets, ends, aim, flags,
                        bh.loss_intervals(rng, total, s * tc.head_loss_rate, tc.head_loss_median, tc.loss_sigma),
                        head_pos, drift, person, cfg, rng)
    for side in ("left", "right"):
        rest = bh.rest_pose(rng, side, cfg)
        losses = bh.loss_intervals(rng, total, s * tc.hand_loss_rate, tc.hand_loss_median, tc.loss_sigma)
        if side == modality:
            hp = table.copy()
            hp[:, :2] = distort(person.hand_bias[side], person.hand_gain[side], table[:, :2])
            cols.update(hand_signals(t, side, onsets, ends, hp, np.column_stack([onsets, ends]), losses,
                                     head_pos, rest, person, cfg, rng))
        else:
            empty = np.zeros((0, 2))
            cols.update(hand_signals(t, side, [], [], np.zeros((0, 3)), empty, losses, head_pos, rest,
                                     person, cfg, rng))
    point_index = np.repeat(np.arange(k), len(local))
    cols["t"] = np.tile(local, k)
    cols["point_index"] = point_index
    return cols
