"""Colours and opacities of what the preview draws over the scene."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Style:
    """Colours (RGB, 0-255) and opacities of the virtual content and the overlay.

    The decision threshold marked on the belief bars is not a matter of style:
    it is the one the decision used, passed to ``render_preview(threshold=...)``.
    """

    ring_rgb: tuple[int, int, int] = (255, 128, 0)  # the instructed target (orange)
    ring_alpha: float = 0.9
    guess_rgb: tuple[int, int, int] = (255, 255, 255)  # the robot's guess (white)
    guess_alpha: float = 0.55
    ghost_rgb: tuple[int, int, int] = (90, 200, 255)  # the virtual robot's poses
    ghost_alpha: tuple[float, float] = (0.3, 0.55)  # first and last ghost along the path
    path_rgb: tuple[int, int, int] = (0, 255, 255)  # end-effector path line
    path_thickness: int = 2
    head_rgb: tuple[int, int, int] = (255, 255, 255)
    head_alpha: float = 0.9
    head_ray_rgb: tuple[int, int, int] = (40, 110, 255)  # blue, as in the wizard's interface
    head_disc_alpha: float = 0.85
    threshold_rgb: tuple[int, int, int] = (255, 60, 60)  # the decision threshold on the belief bars
    n_bars: int = 5  # beliefs shown


DEFAULT_STYLE = Style()
