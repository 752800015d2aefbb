"""Landmark training as a LightningModule: the science only; the Trainer does devices, precision, logging."""

from __future__ import annotations

import lightning as L
import torch

from landmark import losses
from landmark.model import LandmarkAutoencoder, ModelConfig
from landmark.warps import colour_jitter, random_shading, random_tps, warp_images, warp_points

# The settings the losses and augmentations read. Their values come from the config alone
# (configs/landmark/<task>.yaml): no second set of defaults here to disagree with it.
LOSS_KEYS = ("background_floor", "scales", "ssim", "equivariance", "separation", "separation_std", "stillness", "stillness_std")
AUGMENT_KEYS = ("jitter", "shading", "tps_rotation", "tps_scale", "tps_translation", "tps_jitter", "tps_lattice")


def to_float(frames: torch.Tensor, channels_last: bool) -> torch.Tensor:
    """uint8 (B, H, W, 3) -> float (B, 3, H, W) in [0, 1]."""
    x = frames.permute(0, 3, 1, 2).float().div_(255)
    return x.contiguous(memory_format=torch.channels_last) if channels_last else x.contiguous()


class LandmarkModule(L.LightningModule):
    def __init__(self, model: dict, loss: dict, augment: dict, optim: dict, camera: str, channels_last: bool = True,
                 frames_made: dict | None = None):
        """`frames_made`: how the training frames were rendered (landmark.frames.frames_made), kept in the checkpoint."""
        super().__init__()
        self.save_hyperparameters()
        self.model = LandmarkAutoencoder(ModelConfig(**model))
        for section, given, keys in (("loss", loss, LOSS_KEYS), ("augment", augment, AUGMENT_KEYS)):
            missing = [k for k in keys if k not in given]
            if missing:
                raise ValueError(f"landmark config section '{section}' lacks {missing}; "
                                 "fix: copy them from configs/landmark/lift.yaml")
        self.loss_cfg, self.aug = dict(loss), dict(augment)
        self.jitter = colour_jitter(*self.aug["jitter"])
        self.register_buffer("background", torch.zeros(3, self.model.cfg.image_size, self.model.cfg.image_size))
        if channels_last:
            self.model.to(memory_format=torch.channels_last)

    def on_fit_start(self) -> None:
        # The static scene, from the training frames; a resumed run keeps the checkpointed one.
        if not self.background.any():
            self.background.copy_(self.trainer.datamodule.background().to(self.device))

    def losses(self, target_u8: torch.Tensor, source_u8: torch.Tensor, augment: bool) -> dict[str, torch.Tensor]:
        c, cl = self.loss_cfg, self.hparams.channels_last
        target, source = to_float(target_u8, cl), to_float(source_u8, cl)
        shape_in = self.jitter(target) if augment else target  # one jitter serves both shape passes
        if augment and self.aug["shading"]:
            shape_in = random_shading(shape_in, self.aug["shading"])
        landmarks, recon = self.model(shape_in, source)
        weights = losses.motion_weights(target, source, self.background, c["background_floor"])
        out = {"reconstruction": losses.weighted_reconstruction(recon.float(), target, weights, c["scales"], c["ssim"])}
        if augment and c["equivariance"]:
            a = self.aug
            warp = random_tps(len(target), target.device, rotation=a["tps_rotation"], scale=tuple(a["tps_scale"]),
                              translation=a["tps_translation"], jitter=a["tps_jitter"])
            warped_landmarks = self.model.pose(warp_images(shape_in, warp, a["tps_lattice"]))
            out["equivariance"] = c["equivariance"] * losses.equivariance(landmarks, warp_points(warped_landmarks, warp))
        if c["separation"]:
            out["separation"] = c["separation"] * losses.separation(landmarks, c["separation_std"])
        if c["stillness"]:
            out["stillness"] = c["stillness"] * losses.stillness(landmarks, c["stillness_std"])
        out["loss"] = sum(out.values())
        return out

    def training_step(self, batch: tuple[torch.Tensor, torch.Tensor], batch_idx: int) -> torch.Tensor:
        out = self.losses(*batch, augment=True)
        self.log_dict({f"train/{k}": v for k, v in out.items()}, prog_bar=False)
        self.log("loss", out["loss"], prog_bar=True, logger=False)
        return out["loss"]

    def validation_step(self, batch: tuple[torch.Tensor, torch.Tensor], batch_idx: int) -> None:
        out = self.losses(*batch, augment=False)
        self.log("valid/reconstruction", out["reconstruction"], prog_bar=True)

    def configure_optimizers(self) -> torch.optim.Optimizer:
        o = self.hparams.optim
        return torch.optim.Adam(self.model.parameters(), lr=o["lr"], weight_decay=o.get("weight_decay", 0.0))

    @torch.no_grad()
    def landmarks_and_reconstructions(self, target_u8: torch.Tensor,
                                      source_u8: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Eval-mode landmarks (B, K, 2) and reconstructions (B, H, W, 3) uint8, for pictures."""
        was_training = self.training
        self.eval()
        cl = self.hparams.channels_last
        landmarks, recon = self.model(to_float(target_u8.to(self.device), cl), to_float(source_u8.to(self.device), cl))
        self.train(was_training)
        return landmarks.float().cpu(), (recon.float().clamp(0, 1) * 255).round().byte().permute(0, 2, 3, 1).cpu()
