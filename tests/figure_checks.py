"""Checks that a written figure shows something: a PNG of a plausible size in pixels with
a meaningful share of pixels off the white background, in more than a handful of colours."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.image import imread


def assert_figure(path: str | Path, min_pixels: tuple[int, int] = (300, 200), max_pixels: tuple[int, int] = (8000, 8000),
                  min_drawn: float = 0.01, min_colours: int = 8) -> None:
    """``path`` is a PNG at least ``min_pixels`` and at most ``max_pixels`` (width, height)
    with more than ``min_drawn`` of its pixels not white and more than ``min_colours`` colours."""
    path = Path(path)
    assert path.is_file(), f"{path}: no figure"
    image = imread(path)  # PNG: floats in [0, 1], (height, width, channels)
    height, width = image.shape[:2]
    assert min_pixels[0] <= width <= max_pixels[0] and min_pixels[1] <= height <= max_pixels[1], (
        f"{path.name}: {width} x {height} pixels")
    pixels = np.atleast_3d(image)
    rgb = np.round(pixels[..., :3] * 255).astype(np.uint8)
    if pixels.shape[2] == 4:  # a transparent pixel is background too
        rgb[pixels[..., 3] < 0.5] = 255
    rgb = rgb.reshape(-1, rgb.shape[2])
    drawn = float((rgb < 250).any(axis=1).mean())
    assert drawn > min_drawn, f"{path.name}: {100 * drawn:.2f} % of pixels off white"
    colours = len(np.unique(rgb, axis=0))
    assert colours > min_colours, f"{path.name}: {colours} colours"
