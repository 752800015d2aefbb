"""One pretraining run: config + dataset -> OUT/landmarks.ckpt, checkpoints, logs, pictures."""

from __future__ import annotations

import os
from pathlib import Path

import lightning as L
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.loggers import CSVLogger, TensorBoardLogger

from landmark.callbacks import LandmarkPictures
from landmark.checkpoints import WeightsOnlyCheckpointIO
from landmark.config import save_config
from landmark.datamodule import LandmarkDataModule
from landmark.frames import only_camera
from landmark.module import LandmarkModule


def build(cfg: dict, dataset: str | os.PathLike, progress: bool = True) -> tuple[LandmarkModule, LandmarkDataModule]:
    d, t = cfg["data"], cfg["trainer"]
    camera = d["camera"] or only_camera(dataset)  # null: the frames the dataset was rendered with
    dm = LandmarkDataModule(dataset, camera=camera, image_size=d["image_size"], train_key=d["train_key"],
                            valid_key=d["valid_key"], batch_size=d["batch_size"], other_demo_prob=d["other_demo_prob"],
                            gap=tuple(d["gap"]), valid_frames=d["valid_frames"], progress=progress)
    module = LandmarkModule(model={**cfg["model"], "image_size": d["image_size"]}, loss=cfg["loss"], augment=cfg["augment"],
                            optim=cfg["optim"], camera=camera, channels_last=t["channels_last"])
    if t["compile"]:
        module.model.compile()  # in place: state_dict keys unchanged
    return module, dm


def pretrain(cfg: dict, dataset: str | os.PathLike, out: str | os.PathLike, progress: bool = True) -> Path:
    """Train (resuming from OUT/checkpoints/last.ckpt when present) and write OUT/landmarks.ckpt."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    save_config({**cfg, "dataset": str(dataset)}, out / "config.yaml")
    t = cfg["trainer"]
    L.seed_everything(t["seed"], workers=True, verbose=False)
    module, dm = build(cfg, dataset, progress)
    loggers = [CSVLogger(out, name="logs"), TensorBoardLogger(out, name="tensorboard")]
    checkpoints = ModelCheckpoint(dirpath=out / "checkpoints", filename="step_{step:06d}", auto_insert_metric_name=False,
                                  every_n_train_steps=t["checkpoint_every_steps"], save_top_k=-1, save_last=True)
    trainer = L.Trainer(
        max_steps=t["max_steps"], accelerator=t["accelerator"], devices=1, precision=t["precision"],
        gradient_clip_val=t["gradient_clip_val"], val_check_interval=t["val_every_steps"], check_val_every_n_epoch=None,
        num_sanity_val_steps=0, logger=loggers, callbacks=[checkpoints, LandmarkPictures(out)],
        enable_progress_bar=progress, log_every_n_steps=min(50, t["val_every_steps"]), default_root_dir=out,
        enable_model_summary=progress, plugins=[WeightsOnlyCheckpointIO("landmark resume checkpoint")],
    )
    last = out / "checkpoints" / "last.ckpt"
    # Resuming reads last.ckpt weights-only (the plugin above), so a tampered file cannot run code.
    trainer.fit(module, datamodule=dm, ckpt_path=last if last.exists() else None, weights_only=True)
    final = out / "landmarks.ckpt"
    trainer.save_checkpoint(str(final) + ".tmp")
    os.replace(str(final) + ".tmp", final)
    return final

