"""Batched random image warps on the training device (kornia): thin-plate splines, colour jitter and shading.

A warp is a spline T mapping each *output* pixel to the input point it samples. Landmarks are
equivariant when T(landmarks(warped image)) = landmarks(image), which `warp_points` evaluates
with the very spline the image was warped with, so the check needs no inverse.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import kornia
import torch
from kornia.geometry.transform import get_tps_transform, warp_image_tps, warp_points_tps
from torch.nn import functional as F

from landmark.spatial import pixel_centres


@dataclass(frozen=True)
class TPSWarp:
    """One spline per image: kernel centres (B, P, 2), kernel weights (B, P, 2), affine (B, 3, 2)."""

    centres: torch.Tensor
    kernel_weights: torch.Tensor
    affine_weights: torch.Tensor


def random_tps(
    batch: int,
    device: torch.device,
    grid: int = 10,
    rotation: float = math.pi / 8,
    scale: tuple[float, float] = (1.05, 1.15),
    translation: float = 10 / 64,
    jitter: float = 2 / 64,
    generator: torch.Generator | None = None,
) -> TPSWarp:
    """Random similarity transform plus per-point jitter, fitted as a TPS (Dundar et al.'s warp).

    translation and jitter are in normalised units (2 = image width): 10 px and 2 px at 128 px.
    """

    def uniform(*shape: int, low: float, high: float) -> torch.Tensor:
        return torch.rand(*shape, device=device, generator=generator) * (high - low) + low

    g = pixel_centres(grid, device)
    ys, xs = torch.meshgrid(g, g, indexing="ij")
    out_pts = torch.stack([xs.ravel(), ys.ravel()], dim=-1).expand(batch, -1, -1)  # output frame
    angle = uniform(batch, low=-rotation, high=rotation)
    s = uniform(batch, low=scale[0], high=scale[1])
    cos, sin = torch.cos(angle) / s, torch.sin(angle) / s
    rot = torch.stack([torch.stack([cos, -sin], -1), torch.stack([sin, cos], -1)], -2)  # (B, 2, 2)
    shift = uniform(batch, 1, 2, low=-translation, high=translation)
    in_pts = out_pts @ rot.transpose(1, 2) + shift + uniform(*out_pts.shape, low=-jitter, high=jitter)
    with warnings.catch_warnings():  # kornia's notice that kernels centre on the first argument, as used here
        warnings.filterwarnings("ignore", message=".*centres its kernels", category=FutureWarning)
        kernel_weights, affine_weights = get_tps_transform(out_pts, in_pts)
    return TPSWarp(out_pts.contiguous(), kernel_weights, affine_weights)


def warp_images(images: torch.Tensor, warp: TPSWarp, lattice: int | None = 32) -> torch.Tensor:
    """(B, C, H, W) -> the images seen through the warp (border pixels repeat outside).

    With `lattice`, the spline is evaluated on a lattice x lattice grid and the sampling grid
    upsampled bilinearly: a TPS is smooth, and evaluating it at every pixel (lattice=None,
    kornia's warp_image_tps) costs B x H x W x 100 kernel terms, 8x the time here.
    """
    if lattice is None:
        return warp_image_tps(images, warp.centres, warp.kernel_weights, warp.affine_weights, padding_mode="border")
    b, _, h, w = images.shape
    g = pixel_centres(lattice, images.device)
    ys, xs = torch.meshgrid(g, g, indexing="ij")
    points = torch.stack([xs.ravel(), ys.ravel()], -1).expand(b, -1, -1)
    coarse = warp_points(points, warp).reshape(b, lattice, lattice, 2).permute(0, 3, 1, 2)
    grid = F.interpolate(coarse, size=(h, w), mode="bilinear", align_corners=False).permute(0, 2, 3, 1)
    return F.grid_sample(images, grid.to(images.dtype), mode="bilinear", padding_mode="border", align_corners=False)


def warp_points(points: torch.Tensor, warp: TPSWarp) -> torch.Tensor:
    """(B, N, 2) points of the warped image -> where they sample the original image."""
    return warp_points_tps(points, warp.centres, warp.kernel_weights, warp.affine_weights)


def colour_jitter(brightness: float, contrast: float, saturation: float, hue: float) -> torch.nn.Module:
    """Per-image random colour change; the shape path sees only these copies (Dundar: 0.4, 0.4, 0.4, 0.3)."""
    return kornia.augmentation.ColorJitter(brightness, contrast, saturation, hue, p=1.0)


def random_shading(images: torch.Tensor, strength: float, grid: int = 4) -> torch.Tensor:
    """(B, 3, H, W) in [0, 1] times a smooth random brightness field, exp(strength * N(0, 1)) on a grid x grid
    lattice, bilinearly upsampled: unlike colour jitter it differs across the frame, so the tone around an
    object (Can's light start bin, dark target bin) stops being a cue for finding it."""
    b, _, h, w = images.shape
    gains = torch.exp(strength * torch.randn(b, 1, grid, grid, device=images.device))
    return (images * F.interpolate(gains, size=(h, w), mode="bilinear", align_corners=False).to(images.dtype)).clamp(0, 1)
