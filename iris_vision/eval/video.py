"""Rollout videos and a contact sheet: frames with the policy's 16 landmarks drawn (filled dots) and,
for IRIS, the landmarks of the goal it currently holds (hollow rings in the same colours), so a
viewer sees where the policy is and where it has chosen to go next."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from iris_common.files import atomic_output

FPS = 20  # robosuite's control frequency: the video plays in real time
DISPLAY = 256  # frames are upscaled (nearest) to this side so that landmarks stay legible


def _scale_for(size: int) -> int:
    return max(1, DISPLAY // size)


def annotate(frames: np.ndarray, landmarks: np.ndarray | None = None, goals: np.ndarray | None = None) -> np.ndarray:
    """(N, H, W, 3) uint8 -> (N, sH, sW, 3): landmarks (N, K, 2) in [-1, 1] as dots, goals (N, K, 2) as rings.

    A row of goals may be NaN (no goal held yet, or a policy without goals): nothing is drawn for it."""
    from landmark.pictures import draw_landmarks, landmark_colours

    n, h, w, _ = frames.shape
    s = _scale_for(h)
    if landmarks is not None:
        out = draw_landmarks(frames, landmarks, scale=s, radius=max(2, s + 1))
    else:
        out = np.stack([cv2.resize(f, (w * s, h * s), interpolation=cv2.INTER_NEAREST) for f in frames])
    if goals is not None:
        colours = landmark_colours(goals.shape[1])
        radius = max(3, 2 * s + 1)
        for img, points in zip(out, goals):
            if np.isnan(points).any():
                continue
            for (x, y), colour in zip(points, colours):
                centre = (int(round((x + 1) / 2 * w * s)), int(round((y + 1) / 2 * h * s)))
                cv2.circle(img, centre, radius + 1, (0, 0, 0), 1, cv2.LINE_AA)
                cv2.circle(img, centre, radius, tuple(int(c) for c in colour), 1, cv2.LINE_AA)
    return np.ascontiguousarray(out)


def caption(image: np.ndarray, text: str) -> np.ndarray:
    """A copy of `image` with `text` in the top-left corner (white on a dark band)."""
    img = image.copy()
    cv2.rectangle(img, (0, 0), (img.shape[1], 14), (30, 30, 30), -1)
    cv2.putText(img, text, (3, 11), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def write_mp4(path: str | os.PathLike, frames: np.ndarray, fps: int = FPS) -> None:
    """H.264 MP4 via imageio-ffmpeg, written under a temporary name and renamed when complete."""
    import imageio.v2 as imageio

    # imageio-ffmpeg starts ffmpeg with preexec_fn=os.setpgrp, which forces a real fork(): from a
    # process holding ten rendering contexts the kernel's overcommit check refuses it (ENOMEM, every
    # episode of the group lost). Without it Python uses vfork; a Ctrl-C then reaches ffmpeg too,
    # which only ends a .partial file that atomic_output discards.
    os.environ.setdefault("IMAGEIO_FFMPEG_NO_PREVENT_SIGINT", "1")
    path = Path(path)
    # ffmpeg picks the container from the suffix
    with (atomic_output(path, partial=path.with_name(path.stem + ".partial.mp4")) as tmp,
          imageio.get_writer(tmp, fps=fps, codec="libx264", quality=7, macro_block_size=1, ffmpeg_log_level="error") as writer):
        for frame in frames:
            writer.append_data(frame)


def thumbnails(frames: np.ndarray, count: int = 8) -> np.ndarray:
    """`count` frames evenly spaced from first to last (fewer if the episode is shorter)."""
    idx = np.unique(np.linspace(0, len(frames) - 1, min(count, len(frames))).round().astype(int))
    return frames[idx]


def contact_sheet(path: str | os.PathLike, rows: list[np.ndarray]) -> None:
    """One row of thumbnails per episode, as a PNG."""
    from landmark.pictures import grid, save_png

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    save_png(path, grid(rows))
