"""How much of the scene's state the codes hold: linear probes, a pixel-PCA baseline, and jitter."""

from __future__ import annotations

import numpy as np
import torch

ALPHAS = (1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0)


def ridge_fit(x: np.ndarray, y: np.ndarray, alpha: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ridge with an intercept on standardised inputs -> (mean, scale, weights incl. bias row)."""
    mean, scale = x.mean(0), x.std(0)
    scale[scale < 1e-6] = 1.0  # constant inputs stay constant rather than blowing up
    z = np.hstack([(x - mean) / scale, np.ones((len(x), 1))])
    reg = alpha * len(x) * np.eye(z.shape[1])
    reg[-1, -1] = 0  # the intercept is not shrunk
    return mean, scale, np.linalg.solve(z.T @ z + reg, z.T @ y)


def ridge_predict(model: tuple[np.ndarray, np.ndarray, np.ndarray], x: np.ndarray) -> np.ndarray:
    mean, scale, w = model
    return np.hstack([(x - mean) / scale, np.ones((len(x), 1))]) @ w


def r2(y: np.ndarray, pred: np.ndarray) -> float:
    """Coefficient of determination over all output dimensions together."""
    return float(1 - ((y - pred) ** 2).sum() / ((y - y.mean(0)) ** 2).sum())


def mean_error(y: np.ndarray, pred: np.ndarray) -> float:
    """Mean Euclidean distance between prediction and truth, in the targets' units."""
    return float(np.linalg.norm(y - pred, axis=1).mean())


def fit_probe(x_train: np.ndarray, y_train: np.ndarray, groups: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ridge whose alpha is picked on the last fifth of the training groups (demos), then refit on all."""
    ids = np.unique(groups)
    held = np.isin(groups, ids[-max(1, len(ids) // 5):])
    if held.all():
        return ridge_fit(x_train, y_train, ALPHAS[0])
    scores = [mean_error(y_train[held], ridge_predict(ridge_fit(x_train[~held], y_train[~held], a), x_train[held]))
              for a in ALPHAS]
    return ridge_fit(x_train, y_train, ALPHAS[int(np.argmin(scores))])


class PixelPCA:
    """PCA of raw pixels, fitted on a sample of training frames (the probe's baseline).

    Randomised (torch.pca_lowrank): an exact SVD of 4000 x 49152 pixels takes minutes here.
    """

    def __init__(self, frames: np.ndarray, components: int = 32, samples: int = 4000, seed: int = 0):
        idx = np.sort(np.random.default_rng(seed).choice(len(frames), min(samples, len(frames)), replace=False))
        x = torch.from_numpy(frames[idx].reshape(len(idx), -1)).float() / 255
        torch.manual_seed(seed)
        self.mean = x.mean(0)
        _, _, v = torch.pca_lowrank(x - self.mean, q=min(components, len(x)), center=False, niter=4)
        self.components = v  # (pixels, components)

    def __call__(self, frames: np.ndarray, chunk: int = 2048) -> np.ndarray:
        out = [((torch.from_numpy(frames[i:i + chunk].reshape(-1, self.mean.numel())).float() / 255 - self.mean)
                @ self.components).numpy() for i in range(0, len(frames), chunk)]
        return np.concatenate(out)


def jitter_ratio(codes: np.ndarray, starts: np.ndarray) -> float:
    """Mean |second difference| over mean |first difference| of each landmark along each demo.

    Smooth tracking of moving parts gives a small ratio; landmarks that flicker from frame to frame
    give a large one (white noise: about 2).
    """
    accel, speed = [], []
    ends = np.append(starts[1:], len(codes))
    for s, e in zip(starts, ends):
        c = codes[s:e].reshape(e - s, -1, 2)
        if len(c) < 3:
            continue
        speed.append(np.linalg.norm(np.diff(c, axis=0), axis=-1).ravel())
        accel.append(np.linalg.norm(np.diff(c, n=2, axis=0), axis=-1).ravel())
    return float(np.concatenate(accel).mean() / (np.concatenate(speed).mean() + 1e-12))
