"""The landmark autoencoder (IMM / Dundar style, sized for a 2-core CPU).

    target frame ──► PoseEncoder ──► K heatmaps (32x32) ──► spatial softmax ──► (B, K, 2) landmarks
    source frame ──► AppearanceEncoder ──► features (32x32)            │
                                        └──────────► Decoder ◄── Gaussian part maps at 32 and 64 px
                                                        └──► reconstruction of the target frame (128 px by pixel shuffle)

Appearance comes only from the source frame (without `transport`, below) and geometry only from
the target's landmarks, so everything that moves between the two (arm, gripper, cube) must pass
through the coordinates.
Part maps are fed at every decoder scale so a landmark can place a few-pixel object precisely.

With `transport` (Kulkarni et al. 2019, "Transporter"), the decoder's features are the source's
with the windows around the source's and the target's landmarks erased, and the target's own
features (of the colour-jittered copy the pose encoder sees, from the same pass) pasted into the
target's windows. What differs between the frames can then be drawn only where a landmark sits,
so landmarks are pulled onto what moves (on Can's wide frame the plain model parks them on the
static robot base, docs/results.md).

With `paste: parts` the target's windows get no features of the target at all: each landmark
carries one appearance vector, pooled from the source frame under its window there, and the
decoder sees it at the landmark's place in the target (Dundar et al.'s part appearance). An arm
landmark can then no longer draw the can it carries from the target's own pixels: drawing the can
anywhere takes the landmark that looked like the can in the source.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from landmark.spatial import gaussian_maps, spatial_softmax


@dataclass
class ModelConfig:
    num_landmarks: int = 16
    image_size: int = 128
    width: int = 64  # channels of the 32x32 trunk
    gaussian_std: float = 0.05  # of the part maps, normalised units (2 = image width)
    transport: bool = False  # Transporter-style feature transport (module docstring)
    transport_std: float = 0.1  # of the transport windows, normalised units (Can ships 0.05: measured better)
    paste: str = "target"  # what transport draws in the target's windows: "target" features, or the source's "parts"

    def __post_init__(self):
        if self.paste not in ("target", "parts"):
            raise ValueError(f"model.paste is {self.paste!r}; fix: set it to target or parts")
        if self.paste == "parts" and not self.transport:
            raise ValueError("model.paste: parts pastes into transport's windows; fix: set model.transport: true as well")


def conv(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


def trunk(width: int) -> nn.Sequential:
    """128 px RGB -> width channels at 32 px."""
    return nn.Sequential(conv(3, 16, 2), conv(16, 32), conv(32, width, 2), conv(width, width), conv(width, width))


class PoseEncoder(nn.Module):
    """Frames (B, 3, H, W) in [0, 1] -> landmarks (B, K, 2) in [-1, 1]."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.features = trunk(cfg.width)
        self.heatmaps = nn.Conv2d(cfg.width, cfg.num_landmarks, 1)

    def logits(self, frames: torch.Tensor) -> torch.Tensor:
        """(B, K, 32, 32) heatmap logits; the landmarks are their spatial softmax's means."""
        return self.heatmaps(self.features(frames))

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        return spatial_softmax(self.logits(frames))


class Decoder(nn.Module):
    """Source appearance (B, width, 32, 32) + target landmarks -> frames (B, 3, 128, 128)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        k, w = cfg.num_landmarks, cfg.width
        self.std = cfg.gaussian_std
        self.size = cfg.image_size
        self.at32 = nn.Sequential(conv(w + k, w), conv(w, w))
        self.at64 = conv(w + k, 32)
        # 64 px -> 128 px RGB by pixel shuffle: a conv at 128 px would cost more than the rest of the decoder.
        self.rgb = nn.Sequential(nn.Conv2d(32 + k, 12, 3, 1, 1), nn.PixelShuffle(2))

    def forward(self, appearance: torch.Tensor, landmarks: torch.Tensor) -> torch.Tensor:
        channels_last = appearance.is_contiguous(memory_format=torch.channels_last) and not appearance.is_contiguous()

        def parts(size: int) -> torch.Tensor:
            maps = gaussian_maps(landmarks, size, self.std).to(appearance.dtype)
            return maps.contiguous(memory_format=torch.channels_last) if channels_last else maps

        h = self.at32(torch.cat([appearance, parts(self.size // 4)], 1))
        p64 = parts(self.size // 2)
        h = self.at64(torch.cat([F.interpolate(h, scale_factor=2.0, mode="bilinear"), p64], 1))
        return torch.sigmoid(self.rgb(torch.cat([h, p64], 1)))


class LandmarkAutoencoder(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.pose = PoseEncoder(cfg)
        self.appearance = trunk(cfg.width)
        self.decoder = Decoder(cfg)

    def forward(self, shape_frames: torch.Tensor, source_frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """-> (landmarks of shape_frames (B, K, 2), reconstruction (B, 3, H, W))."""
        if not self.cfg.transport:
            landmarks = self.pose(shape_frames)
            return landmarks, self.decoder(self.appearance(source_frames), landmarks)
        b = len(shape_frames)
        # One pass per network over both frames (paste "target"; "parts" needs the source's appearance only):
        # half the calls. Batch norm's statistics then mix the two frames, a path for target information
        # outside the windows that is negligible at batch 32.
        both = torch.cat([shape_frames, source_frames])
        landmarks, source_landmarks = self.pose(both).split(b)
        if self.cfg.paste == "parts":  # the target's features are not drawn: one appearance pass, the source's
            target_features, source_features = None, self.appearance(source_frames)
        else:
            target_features, source_features = self.appearance(both).split(b)
        return landmarks, self.decoder(self.transported(target_features, source_features, landmarks, source_landmarks),
                                       landmarks)

    def transported(self, target_features: torch.Tensor | None, source_features: torch.Tensor, landmarks: torch.Tensor,
                    source_landmarks: torch.Tensor) -> torch.Tensor:
        """Source features with both frames' landmark windows erased, and in the target's windows either the
        target's features or (target_features None: paste "parts") each landmark's source appearance."""
        size, std, dtype = source_features.shape[-1], self.cfg.transport_std, source_features.dtype
        target_maps = gaussian_maps(landmarks, size, std).to(dtype)
        source_maps = gaussian_maps(source_landmarks, size, std).to(dtype)
        target_window = target_maps.amax(1, keepdim=True)
        kept = (1 - source_maps.amax(1, keepdim=True)) * (1 - target_window) * source_features
        if target_features is not None:
            return kept + target_window * target_features
        parts = torch.einsum("bkhw,bchw->bkc", source_maps, source_features) / source_maps.sum((2, 3))[..., None]
        # Where windows overlap, their parts mix in proportion (a weighted mean, bounded as paste "target" is),
        # not add up: 16 landmarks in one clump would otherwise paste 16 times one part's features.
        mix = target_maps / target_maps.sum(1, keepdim=True).clamp_min(1e-6)
        return kept + target_window * torch.einsum("bkhw,bkc->bchw", mix, parts)
