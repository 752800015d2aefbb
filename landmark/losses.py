"""Training losses that need no pretrained network."""

from __future__ import annotations

import torch
from kornia.losses import ssim_loss
from torch.nn import functional as F


def motion_weights(target: torch.Tensor, source: torch.Tensor, background: torch.Tensor, floor: float) -> torch.Tensor:
    """(B, 1, H, W) per-pixel weights: floor + how far target or source is from the static background.

    The cube covers a few pixels of a 128 px frame; weighing all pixels alike lets the decoder
    ignore it. Pixels where either frame differs from the median frame are where the arm and the
    object are (target) or where the source's copy of them must be erased (source).
    """
    diff = torch.maximum((target - background).abs().mean(1, keepdim=True), (source - background).abs().mean(1, keepdim=True))
    return floor + diff


def weighted_reconstruction(pred: torch.Tensor, target: torch.Tensor, weights: torch.Tensor, scales: int,
                            ssim_weight: float) -> torch.Tensor:
    """Weighted L1 at `scales` resolutions (full, 1/2, ...) plus weighted (1 - SSIM) at full size."""
    loss = pred.new_zeros(())
    p, t, w = pred, target, weights
    for s in range(scales):
        if s:
            p, t, w = (F.avg_pool2d(x, 2) for x in (p, t, w))
        loss = loss + ((p - t).abs() * w).sum() / (w.sum() * p.shape[1])
    if ssim_weight:
        dssim = ssim_loss(pred, target, window_size=7, reduction="none").mean(1, keepdim=True)
        loss = loss + ssim_weight * (dssim * weights).sum() / weights.sum()
    return loss


def equivariance(landmarks: torch.Tensor, mapped_back: torch.Tensor) -> torch.Tensor:
    """Mean squared distance between the landmarks of a frame and those of its warped copy mapped back."""
    return ((landmarks - mapped_back) ** 2).sum(-1).mean()


def separation(landmarks: torch.Tensor, std: float) -> torch.Tensor:
    """Penalty for landmarks that sit on top of each other: mean over pairs of exp(-d^2 / 2 std^2)."""
    k = landmarks.shape[1]
    d2 = torch.cdist(landmarks, landmarks).pow(2)
    off_diagonal = ~torch.eye(k, dtype=torch.bool, device=landmarks.device)
    return torch.exp(-d2 / (2 * std**2))[:, off_diagonal].mean()


def stillness(landmarks: torch.Tensor, min_std: float) -> torch.Tensor:
    """Penalty for landmarks that barely move over the batch: mean over landmarks of relu(1 - std / min_std)^2.

    A batch holds frames of many demos and times, so a landmark on the arm or the object spreads
    over the frame while one parked on the static scene (a bin corner, the robot's base) does not.
    Nothing in the reconstruction loss moves a parked landmark (the appearance path already
    rebuilds the static scene); this does, and it is zero for every landmark that moves `min_std`.
    """
    std = landmarks.float().var(0).sum(-1).clamp_min(1e-12).sqrt()  # (K,) spread of each landmark over the batch
    return torch.relu(1 - std / min_std).pow(2).mean()
