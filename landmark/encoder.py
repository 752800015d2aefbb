"""`LandmarkEncoder`: frames -> 32-D landmark codes. The one entry point for dataset encoding and live rollouts."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch
from torch import nn

from iris_common.files import file_sha256
from landmark.checkpoints import CheckpointError, load_checkpoint
from landmark.model import ModelConfig, PoseEncoder
from landmark.spatial import softmax_maps


class LandmarkEncoder(nn.Module):
    """Pose encoder of a trained landmark model, in eval mode.

    encoder(frames) takes uint8 (B, H, W, 3) or float (B, H, W, 3) in [0, 1] (numpy or torch) and
    returns (B, 2K) float32 [x0, y0, x1, y1, ...] in [-1, 1] on the encoder's device.
    """

    def __init__(self, cfg: ModelConfig, camera: str, checkpoint: str | None = None, sha256: str | None = None,
                 frames_made: dict | None = None):
        super().__init__()
        self.cfg = cfg
        self.pose = PoseEncoder(cfg)
        self.camera = camera
        self.frames_made = frames_made  # how its training frames were rendered (None: the file did not say)
        self.checkpoint = checkpoint
        self.sha256 = sha256
        self.eval()

    @property
    def image_size(self) -> int:
        return self.cfg.image_size

    @property
    def code_dim(self) -> int:
        return 2 * self.cfg.num_landmarks

    @classmethod
    def load(cls, path: str | os.PathLike, device: str | torch.device = "cpu") -> LandmarkEncoder:
        path = Path(path)
        ckpt = load_checkpoint(path, "landmark checkpoint", "train one with scripts/pretrain_landmarks.py, or copy its "
                               "landmarks.ckpt again")
        if not isinstance(ckpt.get("hyper_parameters"), dict) or "model" not in ckpt["hyper_parameters"]:
            raise CheckpointError(path, "not a landmark checkpoint (no hyper_parameters.model)",
                                  "pass the landmarks.ckpt written by scripts/pretrain_landmarks.py")
        hp = ckpt["hyper_parameters"]
        enc = cls(ModelConfig(**hp["model"]), hp["camera"], str(path), file_sha256(path), hp.get("frames_made"))
        prefix = "model.pose."
        enc.pose.load_state_dict({k[len(prefix):]: v for k, v in ckpt["state_dict"].items() if k.startswith(prefix)})
        return enc.to(device).eval()

    def check_frames(self, shape: tuple[int, ...]) -> None:
        s = self.image_size
        if len(shape) != 4 or shape[1:] != (s, s, 3):
            raise ValueError(f"landmark encoder {self.checkpoint or ''} expects ({s}, {s}, 3) frames of camera "
                             f"'{self.camera}', got shape {tuple(shape)}; render frames with --size {s} --camera {self.camera}")

    def _batches(self, frames: np.ndarray | torch.Tensor, batch_size: int) -> Iterator[torch.Tensor]:
        """Frames (B, H, W, 3) -> float (b, 3, H, W) batches in [0, 1], channels-last, on the encoder's device."""
        frames = torch.as_tensor(frames)
        self.check_frames(tuple(frames.shape))
        device = next(self.parameters()).device
        for chunk in frames.split(batch_size):
            x = chunk.to(device).permute(0, 3, 1, 2)
            # Float frames must be in [0, 1]: floats in 0-255 would encode, without complaint, to garbage.
            if x.dtype != torch.uint8 and float(x.max()) > 1.0:
                raise ValueError(f"landmark encoder {self.checkpoint or ''} got float frames with values up to "
                                 f"{float(x.max()):.0f}; it reads uint8 (0-255) or float in [0, 1]: pass the uint8 "
                                 "frames, or divide by 255")
            x = x.float() / 255 if x.dtype == torch.uint8 else x.float()
            yield x.contiguous(memory_format=torch.channels_last)

    @torch.inference_mode()
    def forward(self, frames: np.ndarray | torch.Tensor, batch_size: int = 256) -> torch.Tensor:
        codes = [self.pose(x).reshape(len(x), -1) for x in self._batches(frames, batch_size)]
        return torch.cat(codes).float()

    @torch.inference_mode()
    def heatmaps(self, frames: np.ndarray | torch.Tensor, batch_size: int = 256) -> torch.Tensor:
        """(B, K, 32, 32) float32 probabilities whose means are the landmarks: where each landmark's mass lies."""
        return torch.cat([softmax_maps(self.pose.logits(x)) for x in self._batches(frames, batch_size)])
