"""PNG files of preview images (RGB in memory, written atomically)."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from fusion.data import atomic


def save_png(path, image: np.ndarray) -> Path:
    """Writes an RGB image as PNG (creating the folder; beside, then renamed, so a
    reader never sees half a file); returns the path."""
    path = Path(path)
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"save_png: expected an (H, W, 3) uint8 RGB image, got {image.shape} {image.dtype}")
    with atomic.replacing(path) as tmp:  # the temporary keeps the suffix: OpenCV picks the format by it
        if not cv2.imwrite(str(tmp), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
            raise OSError(f"save_png: could not write {path}")
    return path


def load_png(path) -> np.ndarray:
    """Reads a PNG written by :func:`save_png` back as RGB."""
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise OSError(f"load_png: could not read {path}")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
