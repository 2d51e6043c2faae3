"""Writes test-card.png: the asymmetric test image of the textured scenes (nothing is downloaded).
A red bar along the top edge, a blue one down the left, a green quadrant at the top right, an
arrow-like diagonal and a grey ramp: a mirrored or rotated mapping shows at once.

    python scenes/textures/make_test_image.py
"""

from pathlib import Path

import numpy as np
from PIL import Image

W, H = 64, 32


def test_card() -> np.ndarray:
    """(H, W, 3) uint8 sRGB."""
    y, x = np.mgrid[0:H, 0:W]
    img = np.stack([np.full((H, W), 40 + 150 * x / W)] * 3, -1)  # grey ramp, dark on the left
    img[(x >= W // 2) & (y < H // 2)] = (40, 170, 60)  # green top-right quadrant
    img[np.abs(y - x * H / W) < 1.2] = (250, 230, 40)  # yellow diagonal from the top left
    img[y < 3] = (220, 30, 30)  # red top edge
    img[:, :3] = (30, 60, 220)  # blue left edge
    return img.astype(np.uint8)


if __name__ == "__main__":
    Image.fromarray(test_card()).save(Path(__file__).with_name("test-card.png"))
