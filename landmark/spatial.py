"""Heatmaps to coordinates and back.

Coordinates are (x, y) in the normalised frame of `grid_sample` with align_corners=False: pixel
column i of a width-w map sits at x = (2i + 1) / w - 1. The same point therefore has the same
coordinates at every resolution, and kornia's warps use this frame too.
"""

from __future__ import annotations

import torch


def pixel_centres(size: int, device: torch.device | None = None, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """(size,) normalised coordinates of the pixel centres along one axis."""
    return (2 * torch.arange(size, device=device, dtype=dtype) + 1) / size - 1


def softmax_maps(heatmaps: torch.Tensor) -> torch.Tensor:
    """(B, K, H, W) logits -> (B, K, H, W) float32 probabilities, each map summing to 1."""
    b, k, h, w = heatmaps.shape
    return torch.softmax(heatmaps.float().reshape(b, k, h * w), dim=-1).reshape(b, k, h, w)


def spatial_softmax(heatmaps: torch.Tensor) -> torch.Tensor:
    """(B, K, H, W) logits -> (B, K, 2) expected (x, y) under the softmax over each map."""
    b, k, h, w = heatmaps.shape
    prob = softmax_maps(heatmaps)
    xs = pixel_centres(w, heatmaps.device)
    ys = pixel_centres(h, heatmaps.device)
    x = (prob.sum(dim=2) * xs).sum(dim=-1)
    y = (prob.sum(dim=3) * ys).sum(dim=-1)
    return torch.stack([x, y], dim=-1)


def gaussian_maps(coords: torch.Tensor, size: int, std: float) -> torch.Tensor:
    """(B, K, 2) coordinates -> (B, K, size, size) isotropic Gaussian part maps, peak 1."""
    grid = pixel_centres(size, coords.device, coords.dtype)
    dx = (grid[None, None, :] - coords[..., 0:1]) ** 2  # (B, K, W)
    dy = (grid[None, None, :] - coords[..., 1:2]) ** 2  # (B, K, H)
    return torch.exp(-(dy[..., :, None] + dx[..., None, :]) / (2 * std**2))
