"""The heads-up overlay, drawn with OpenCV over the finished image: the top beliefs
as bars with the decision threshold marked, a legend, the speech hypothesis (as
in the wizard's interface) and an optional caption.  Sizes scale with the image
width (laid out for 640 px).
"""
from __future__ import annotations

import textwrap
from collections.abc import Mapping

import cv2
import numpy as np

from planner.preview.style import Style

FONT = cv2.FONT_HERSHEY_SIMPLEX
OTHER_BAR_RGB = (170, 170, 170)  # a belief bar neither marked as the target nor as the guess
BAR_BACKGROUND_RGB = (60, 60, 60)


def draw_text(img, s: str, org, scale: float, rgb=(255, 255, 255), thick: int = 1) -> None:
    """Text with a dark outline, readable over any background."""
    x, y = int(org[0]), int(org[1])
    # A dark outline from offset copies (a thicker stroke would also advance wider in OpenCV).
    for dx, dy in ((-1, -1), (1, -1), (-1, 1), (1, 1)):
        cv2.putText(img, s, (x + dx, y + dy), FONT, scale, (0, 0, 0), thick, cv2.LINE_AA)
    cv2.putText(img, s, (x, y), FONT, scale, tuple(rgb), thick, cv2.LINE_AA)


def darken_panel(img, x0, y0, x1, y1, alpha: float = 0.55) -> None:
    """Darkens a rectangle of ``img`` (in place) behind text."""
    x0, y0 = max(0, int(x0)), max(0, int(y0))
    x1, y1 = min(img.shape[1], int(x1)), min(img.shape[0], int(y1))
    if x1 > x0 and y1 > y0:
        roi = img[y0:y1, x0:x1]
        roi[:] = (roi * (1.0 - alpha)).astype(np.uint8)


def describe(world, oid: str) -> str:
    """"colour size shape" of an object of the world."""
    row = world.objects.get(oid, {})
    return " ".join(str(row.get(k, "")) for k in ("colour", "size", "shape")).strip()


def draw_belief_bars(img, world, beliefs: Mapping[str, float], *, guess_id, target_id, threshold: float,
                     style: Style) -> None:
    """The top ``style.n_bars`` beliefs, top left, each bar marked at ``threshold``."""
    s = img.shape[1] / 640.0
    fs, line = 0.45 * s, int(round(18 * s))
    top = sorted(beliefs.items(), key=lambda kv: (-kv[1], kv[0]))[: style.n_bars]
    bar_w = int(120 * s)
    x0, y0 = int(8 * s), int(8 * s)
    darken_panel(img, x0 - 4, y0 - 4, x0 + bar_w + int(190 * s), y0 + line * (len(top) + 1) + 4)
    draw_text(img, "robot's belief", (x0, y0 + line - 5 * s), fs)
    tx = x0 + int(round(bar_w * threshold))
    for i, (oid, prob) in enumerate(top):
        y = y0 + line * (i + 1)
        prob = float(np.clip(prob, 0.0, 1.0))
        rgb = style.ring_rgb if oid == target_id else style.guess_rgb if oid == guess_id else OTHER_BAR_RGB
        cv2.rectangle(img, (x0, y + 3), (x0 + bar_w, y + line - 3), BAR_BACKGROUND_RGB, -1)
        cv2.rectangle(img, (x0, y + 3), (x0 + int(round(bar_w * prob)), y + line - 3), rgb, -1)
        cv2.line(img, (tx, y + 1), (tx, y + line - 1), style.threshold_rgb, 1)
        draw_text(img, f"{prob:4.2f} {oid} {describe(world, oid)}", (x0 + bar_w + 6 * s, y + line - 5 * s), fs, rgb)


def draw_legend(img, entries, style: Style) -> None:
    """``entries`` [(rgb, label)] as colour swatches, top right."""
    w = img.shape[1]
    s = w / 640.0
    fs, line = 0.45 * s, int(round(18 * s))
    lw = int(150 * s)
    x0, y0 = w - lw - int(8 * s), int(8 * s)
    darken_panel(img, x0 - 4, y0 - 4, w - int(4 * s), y0 + line * len(entries) + 4)
    for i, (rgb, label) in enumerate(entries):
        y = y0 + line * i
        cv2.rectangle(img, (x0, y + 4), (x0 + int(12 * s), y + line - 4), tuple(rgb), -1)
        draw_text(img, label, (x0 + int(18 * s), y + line - 5 * s), fs)


def draw_speech(img, speech_text: str) -> None:
    """The last two wrapped lines of the speech hypothesis, bottom centre."""
    h, w = img.shape[:2]
    s = w / 640.0
    lines = textwrap.wrap(speech_text, width=max(10, int(48 * s))) or [speech_text]
    lines = lines[-2:]
    sizes = [cv2.getTextSize(t, FONT, 0.6 * s, 1)[0] for t in lines]
    bw = max(sz[0] for sz in sizes)
    y_bottom = h - int(10 * s)
    lh = int(24 * s)
    darken_panel(img, (w - bw) // 2 - 8, y_bottom - lh * len(lines) - 4, (w + bw) // 2 + 8, y_bottom + 6)
    for i, t in enumerate(lines):
        draw_text(img, t, ((w - sizes[i][0]) // 2, y_bottom - lh * (len(lines) - 1 - i)), 0.6 * s)


def draw_overlays(img, world, *, guess_id, target_id, beliefs, speech_text: str, has_plan: bool, threshold: float,
                  style: Style, caption: str = "") -> None:
    """Belief bars (when ``beliefs``), legend, speech hypothesis and caption, in place."""
    if beliefs:
        draw_belief_bars(img, world, beliefs, guess_id=guess_id, target_id=target_id, threshold=threshold,
                         style=style)
    entries = [(style.ring_rgb, "block to request")] if target_id else []
    if guess_id:
        entries.append((style.guess_rgb, "robot's guess"))
    if has_plan:
        entries.append((style.ghost_rgb, "planned motion"))
    if entries:
        draw_legend(img, entries, style)
    if speech_text:
        draw_speech(img, speech_text)
    if caption:
        s = img.shape[1] / 640.0
        draw_text(img, caption, (int(8 * s), img.shape[0] - int(10 * s)), 0.45 * s)
