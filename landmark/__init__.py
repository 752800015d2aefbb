"""Unsupervised landmarks from images (IMM / Dundar style): frames -> K (x, y) landmark coordinates.

Knows nothing of robots or IRIS. Entry point: `LandmarkEncoder.load(ckpt)(frames) -> (B, 2K)`.
"""

from __future__ import annotations

__all__ = ["LandmarkEncoder"]


def __getattr__(name: str):
    # Imported on first use, so that the light modules (landmark.progress, used by torch-free
    # processes such as demo collection) do not import torch through this package.
    if name == "LandmarkEncoder":
        from landmark.encoder import LandmarkEncoder

        return LandmarkEncoder
    raise AttributeError(f"module 'landmark' has no attribute {name!r}")
