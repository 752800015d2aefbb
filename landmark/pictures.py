"""PNG pictures of landmarks: held-out frames with the landmarks drawn, reconstructions beside them."""

from __future__ import annotations

import os

import cv2
import numpy as np
from matplotlib import colormaps

from iris_common.files import atomic_output


def landmark_colours(k: int) -> np.ndarray:
    """(k, 3) uint8 RGB, a fixed colour per landmark index (tab20)."""
    return (np.array([colormaps["tab20"](i % 20)[:3] for i in range(k)]) * 255).astype(np.uint8)


def draw_landmarks(frames: np.ndarray, landmarks: np.ndarray, scale: int = 2, radius: int = 3) -> np.ndarray:
    """(B, H, W, 3) uint8 frames, (B, K, 2) normalised (x, y) -> (B, sH, sW, 3) with a dot per landmark."""
    b, h, w, _ = frames.shape
    colours = landmark_colours(landmarks.shape[1])
    out = []
    for frame, points in zip(frames, landmarks):
        img = np.ascontiguousarray(cv2.resize(frame, (w * scale, h * scale), interpolation=cv2.INTER_NEAREST))
        for (x, y), colour in zip(points, colours):
            centre = (int(round((x + 1) / 2 * w * scale)), int(round((y + 1) / 2 * h * scale)))
            cv2.circle(img, centre, radius + 1, (0, 0, 0), -1, cv2.LINE_AA)
            cv2.circle(img, centre, radius, tuple(int(c) for c in colour), -1, cv2.LINE_AA)
        out.append(img)
    return np.stack(out)


def draw_heatmaps(frames: np.ndarray, maps: np.ndarray, scale: int = 2) -> np.ndarray:
    """(B, H, W, 3) uint8 frames, (B, h, w) one landmark's probabilities -> (B, sH, sW, 3): the frame dimmed and
    the map in green, each scaled to its own peak, so a second mode shows as well as the first."""
    b, h, w, _ = frames.shape
    peak = maps.reshape(b, -1).max(1)[:, None, None]
    alpha = np.stack([cv2.resize(m, (w * scale, h * scale), interpolation=cv2.INTER_NEAREST)
                      for m in (maps / np.maximum(peak, 1e-12)).astype(np.float32)])[..., None]
    big = np.stack([cv2.resize(f, (w * scale, h * scale), interpolation=cv2.INTER_NEAREST) for f in frames])
    green = np.array([0, 255, 0], np.float32)
    return (big * (0.45 + 0.2 * (1 - alpha)) + green * 0.55 * alpha).clip(0, 255).astype(np.uint8)


def grid(rows: list[np.ndarray], pad: int = 2) -> np.ndarray:
    """Rows of (B, H, W, 3) images -> one image, white padding."""
    h, w = rows[0].shape[1:3]
    cols = max(len(r) for r in rows)
    canvas = np.full((len(rows) * (h + pad) + pad, cols * (w + pad) + pad, 3), 255, np.uint8)
    for i, row in enumerate(rows):
        for j, img in enumerate(row):
            y, x = pad + i * (h + pad), pad + j * (w + pad)
            canvas[y:y + h, x:x + w] = cv2.resize(img, (w, h), interpolation=cv2.INTER_NEAREST)
    return canvas


def save_png(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write via a temporary name so a reader never sees half a file."""
    path = os.fspath(path)
    with atomic_output(path, partial=path + ".tmp.png") as tmp:  # cv2 picks the format from the suffix
        if not cv2.imwrite(str(tmp), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):  # cv2 reports a failed write by its result alone
            raise OSError(f"{path}: the picture could not be written; fix: free disk space or choose another --out")
