"""(target, source) frame pairs for landmark training, as a LightningDataModule."""

from __future__ import annotations

import os

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from iris_common.hdf5 import DatasetError
from landmark.frames import Frames, load_frames, split_demos


class FramePairs(Dataset):
    """Item i: (frame i, a source frame) as uint8 (H, W, 3) tensors.

    The source is, with probability `other_demo_prob`, any frame of another demo, else a frame of
    the same demo `gap` steps away. Other demos put the cube elsewhere, so the decoder cannot copy
    the target's cube from the source and has to place it from the landmarks (docs/design.md, The landmark model).
    """

    def __init__(self, frames: Frames, other_demo_prob: float, gap: tuple[int, int], seed: int | None = None):
        self.images = torch.from_numpy(frames.images)
        self.frames = frames
        self.other_demo_prob = other_demo_prob
        self.gap = gap
        self.seed = seed  # fixed pairs (validation) when set

    def __len__(self) -> int:
        return len(self.images)

    def source_index(self, i: int, rng: np.random.Generator) -> int:
        f = self.frames
        d = f.demo[i]
        if len(f.names) > 1 and rng.random() < self.other_demo_prob:
            other = rng.integers(len(f.names) - 1)
            other += other >= d
            return int(f.start[other] + rng.integers(f.lengths[other]))
        lo, hi = f.start[d], f.start[d] + f.lengths[d] - 1
        step = int(rng.integers(self.gap[0], self.gap[1] + 1)) * (1 if rng.random() < 0.5 else -1)
        j = i + step if lo <= i + step <= hi else i - step
        return int(np.clip(j, lo, hi))

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor]:
        seed = self.seed * 1_000_003 + i if self.seed is not None else int(torch.randint(1 << 62, ()))
        return self.images[i], self.images[self.source_index(i, np.random.default_rng(seed))]


class LandmarkDataModule(L.LightningDataModule):
    """Frames of the training demos for fitting; frames of held-out demos for validation and pictures."""

    def __init__(self, dataset: str | os.PathLike, camera: str = "frontview", image_size: int = 128,
                 train_key: str | None = None, valid_key: str | None = None, batch_size: int = 32,
                 other_demo_prob: float = 1.0, gap: tuple[int, int] = (3, 40), valid_frames: int = 256,
                 num_workers: int = 0, progress: bool = True):
        super().__init__()
        self.save_hyperparameters()
        self.train: Frames | None = None
        self.valid: Frames | None = None

    def setup(self, stage: str | None = None) -> None:
        if self.train is not None:
            return
        h = self.hparams
        train_demos, valid_demos = split_demos(h.dataset, h.train_key, h.valid_key)
        self.train = load_frames(h.dataset, train_demos, h.camera, h.image_size, h.progress)
        self.valid = load_frames(h.dataset, valid_demos, h.camera, h.image_size, h.progress)
        # Training batches drop the last partial one: with fewer frames than a batch there is no
        # batch at all, and the run would "finish" with the untrained encoder.
        if len(self.train.images) < h.batch_size:
            split = f"mask/{h.train_key}" if h.train_key else "the training split"  # null: mask/train or every tenth held out
            raise DatasetError(h.dataset, f"{split} ({len(self.train.names)} demos) has "
                               f"{len(self.train.images)} frames, fewer than one batch of {h.batch_size}",
                               f"add demos, or lower data.batch_size to at most {len(self.train.images)}")

    def background(self, samples: int = 512) -> torch.Tensor:
        """(3, H, W) float median of training frames: the static scene, for motion weighting."""
        idx = np.random.default_rng(0).choice(len(self.train.images), min(samples, len(self.train.images)), replace=False)
        median = np.median(self.train.images[np.sort(idx)], axis=0)
        return torch.from_numpy(median).permute(2, 0, 1).float() / 255

    def picture_frames(self, count: int = 8) -> torch.Tensor:
        """(count, H, W, 3) uint8 held-out frames spread over the held-out demos and their lengths."""
        idx = np.linspace(0, len(self.valid.images) - 1, count).round().astype(int)
        return torch.from_numpy(self.valid.images[idx])

    def train_dataloader(self) -> DataLoader:
        h = self.hparams
        pairs = FramePairs(self.train, h.other_demo_prob, tuple(h.gap))
        return DataLoader(pairs, batch_size=h.batch_size, shuffle=True, drop_last=True, num_workers=h.num_workers)

    def val_dataloader(self) -> DataLoader:
        h = self.hparams
        pairs = FramePairs(self.valid, h.other_demo_prob, tuple(h.gap), seed=0)
        step = max(1, len(pairs) // h.valid_frames)
        subset = torch.utils.data.Subset(pairs, range(0, len(pairs), step)[: h.valid_frames])
        return DataLoader(subset, batch_size=h.batch_size, num_workers=h.num_workers)
