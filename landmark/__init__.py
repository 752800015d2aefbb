"""Unsupervised landmarks from images (IMM / Dundar style): frames -> K (x, y) landmark coordinates.

Knows nothing of robots or IRIS. Entry point: `LandmarkEncoder.load(ckpt)(frames) -> (B, 2K)`.
"""

from landmark.encoder import LandmarkEncoder

__all__ = ["LandmarkEncoder"]
