"""One pretraining run: config + dataset -> OUT/landmarks.ckpt, checkpoints, logs, pictures."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import lightning as L
from lightning.pytorch.loggers import CSVLogger, TensorBoardLogger

from iris_common.config import load_yaml, save_yaml
from iris_common.files import file_sha256
from iris_common.hdf5 import DatasetError
from iris_common.precision import resolve_precision
from landmark.callbacks import LandmarkPictures
from landmark.checkpoints import AtomicWeightsOnlyCheckpointIO, CheckpointError, load_checkpoint, step_checkpoints
from landmark.datamodule import LandmarkDataModule
from landmark.distributed import is_ddp_worker
from landmark.frames import frames_made, only_camera, split_demos
from landmark.model import ModelConfig
from landmark.module import LandmarkModule
from landmark.progress import lightning_progress


def build(cfg: dict, dataset: str | os.PathLike, progress: bool = True) -> tuple[LandmarkModule, LandmarkDataModule]:
    d, t = cfg["data"], cfg["trainer"]
    camera = d["camera"] or only_camera(dataset)  # null: the frames the dataset was rendered with
    dm = LandmarkDataModule(dataset, camera=camera, image_size=d["image_size"], train_key=d["train_key"],
                            valid_key=d["valid_key"], batch_size=d["batch_size"], other_demo_prob=d["other_demo_prob"],
                            gap=tuple(d["gap"]), valid_frames=d["valid_frames"], progress=progress)
    module = LandmarkModule(model={**cfg["model"], "image_size": d["image_size"]}, loss=cfg["loss"], augment=cfg["augment"],
                            optim=cfg["optim"], camera=camera, channels_last=t["channels_last"], frames_made=frames_made(dataset))
    if t["compile"]:
        module.model.compile()  # in place: state_dict keys unchanged
    return module, dm


# What a resumed run may change: how long it trains, where and at what float precision, not what it learns from
# or how (a bf16 run resumed on a CPU without native bf16 goes on in fp32: precision auto).
RESUMABLE_CHANGES = {"trainer": ("max_steps", "accelerator", "compile", "channels_last", "strategy", "precision")}
# The filter keys, compared by the demos they select: null and robomimic's train/valid name one split
# on a file that has both (split_demos).
SPLIT_KEYS = ("train_key", "valid_key")
# Trainer settings a config may leave out (configs written before DDP or fine-tuning): one process, random weights.
TRAINER_DEFAULTS = {"devices": 1, "strategy": "auto", "num_nodes": 1, "init_weights": None}


def with_trainer_defaults(cfg: dict) -> dict:
    """cfg with TRAINER_DEFAULTS filled into its trainer section where absent, so that
    `--set trainer.strategy=ddp --set trainer.devices=N` applies to any config (DDP: gradients
    averaged over the N processes, data.batch_size per process, the frames split between them)."""
    return {**cfg, "trainer": {**TRAINER_DEFAULTS, **cfg.get("trainer", {})}}


def with_model_defaults(cfg: dict) -> dict:
    """cfg with ModelConfig's defaults filled into its model section where absent: a run whose config
    predates a model key (model.transport) was built with that key's default. Hence a model key's
    default, once shipped, never changes: a new behaviour gets a new key."""
    return {**cfg, "model": {**asdict(ModelConfig()), **cfg.get("model", {})}}


def run_record(cfg: dict, dataset: str | os.PathLike) -> dict:
    """The config as saved in OUT/config.yaml: with the dataset it trains on, by absolute path and size,
    and the weights it started from (trainer.init_weights) by content, which a later copy may replace."""
    dataset = Path(dataset)
    record = {**cfg, "dataset": str(dataset.resolve()), "dataset_bytes": dataset.stat().st_size if dataset.exists() else None}
    init = cfg.get("trainer", {}).get("init_weights")
    if init:
        if not Path(init).is_file():
            raise CheckpointError(init, "trainer.init_weights names no file",
                                  "pass a landmarks.ckpt written by scripts/pretrain_landmarks.py, or null for random weights")
        record["init_weights_sha256"] = file_sha256(init)
    return record


def _flat(record: dict, prefix: str = "") -> dict:
    """{"trainer": {"seed": 0}} -> {"trainer.seed": 0}, so that differences can be named key by key."""
    out = {}
    for k, v in record.items():
        out.update(_flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out


def check_resume_matches(saved: dict, now: dict, last: Path, config: Path) -> None:
    """A rerun resumes OUT/checkpoints/last.ckpt: refuse it when the dataset or the config differ from
    the run's saved ones (other than RESUMABLE_CHANGES), since the result would be neither run. The
    filter keys count by the split they resolve to, a model key either side lacks as ModelConfig's default."""
    if Path(saved.get("dataset", "")).resolve() != Path(now["dataset"]):
        raise CheckpointError(last, f"resuming would continue a run on another dataset ({saved.get('dataset')}, "
                              f"now {now['dataset']})", f"pass --dataset {saved.get('dataset')} to resume it, or a new --out")
    if saved.get("dataset_bytes") is not None and saved["dataset_bytes"] != now["dataset_bytes"]:
        raise CheckpointError(last, f"the dataset {now['dataset']} has changed since this run began ({saved['dataset_bytes']} "
                              f"bytes then, {now['dataset_bytes']} now)", "pass a new --out to train on the file as it is now")
    keys_then, keys_now = ([r.get("data", {}).get(k) for k in SPLIT_KEYS] for r in (saved, now))
    # resolved only when a key changed: the same keys select the same demos without reading the file
    if keys_then != keys_now and split_demos(now["dataset"], *keys_then) != split_demos(now["dataset"], *keys_now):
        renamed = [f"data.{k}: {a!r} -> {b!r}" for k, a, b in zip(SPLIT_KEYS, keys_then, keys_now) if a != b]
        raise CheckpointError(last, f"resuming with another split of the demos than the run's ({', '.join(renamed)})",
                              f"rerun with --config {config} to resume it, or pass a new --out")
    free = ({f"{section}.{k}" for section, keys in RESUMABLE_CHANGES.items() for k in keys} | {"dataset", "dataset_bytes"}
            | {f"data.{k}" for k in SPLIT_KEYS})
    before, after = _flat(with_model_defaults(saved)), _flat(with_model_defaults(now))
    changed = [f"{k}: {before.get(k)!r} -> {after.get(k)!r}" for k in sorted(set(before) | set(after))
               if k not in free and before.get(k) != after.get(k)]
    if changed:
        raise CheckpointError(last, f"resuming with another config than the run's ({', '.join(changed[:4])})",
                              f"rerun with --config {config} to resume it, or pass a new --out")


def load_init_weights(module: LandmarkModule, path: str | os.PathLike) -> None:
    """Start `module` from another run's autoencoder weights (fine-tuning, e.g. with another model.paste):
    the networks only, not that run's optimiser, step count or background."""
    fix = "pass a landmarks.ckpt or checkpoints/last.ckpt written by scripts/pretrain_landmarks.py"
    ckpt = load_checkpoint(path, "landmark checkpoint to start from", fix)
    state = {k[len("model."):]: v for k, v in ckpt.get("state_dict", {}).items() if k.startswith("model.")}
    if not state:
        raise CheckpointError(path, "holds no landmark autoencoder weights (no state_dict model.*)", fix)
    mine = module.model.state_dict()
    unfit = sorted(k for k in mine.keys() | state.keys() if k not in state or k not in mine or state[k].shape != mine[k].shape)
    if unfit:
        raise CheckpointError(path, f"its weights do not fit this model ({', '.join(unfit[:3])} ...)",
                              "start from a run with the same model.num_landmarks and model.width")
    module.model.load_state_dict(state)


def pretrain(cfg: dict, dataset: str | os.PathLike, out: str | os.PathLike, progress: bool = True,
             callbacks: Sequence[L.Callback] = ()) -> Path:
    """Train (resuming from OUT/checkpoints/last.ckpt when present) and write OUT/landmarks.ckpt.

    `callbacks` go before the run's own: e.g. the caller's stop at a step boundary on SIGINT/SIGTERM,
    which saves OUT/checkpoints/last.ckpt first (scripts/pretrain_landmarks.py)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    last = out / "checkpoints" / "last.ckpt"
    t = cfg["trainer"]
    precision = resolve_precision(t["precision"], t["accelerator"], "trainer.precision")  # before the run's config is written
    record = run_record(cfg, dataset)
    worker = is_ddp_worker()  # under DDP, a rank other than 0: rank 0 checked and wrote the run directory
    if last.exists() and (out / "config.yaml").exists() and not worker:
        check_resume_matches(with_trainer_defaults(load_yaml(out / "config.yaml")), with_trainer_defaults(record),
                             last, out / "config.yaml")
    if not worker:
        save_yaml(record, out / "config.yaml")
    L.seed_everything(t["seed"], workers=True, verbose=False)
    module, dm = build(cfg, dataset, progress)
    if t.get("init_weights") and not last.exists():  # a resumed run has its own weights
        load_init_weights(module, t["init_weights"])
    loggers = [CSVLogger(out, name="logs"), TensorBoardLogger(out, name="tensorboard")]
    checkpoints = step_checkpoints(out / "checkpoints", "step_{step:06d}", t["checkpoint_every_steps"])
    trainer = L.Trainer(
        max_steps=t["max_steps"], accelerator=t["accelerator"], devices=t.get("devices", 1), strategy=t.get("strategy", "auto"),
        num_nodes=int(t.get("num_nodes", 1)), precision=precision,
        gradient_clip_val=t["gradient_clip_val"], val_check_interval=t["val_every_steps"], check_val_every_n_epoch=None,
        num_sanity_val_steps=0, logger=loggers,
        callbacks=[*callbacks, checkpoints, LandmarkPictures(out), *lightning_progress(progress)],
        enable_progress_bar=progress, log_every_n_steps=min(50, t["val_every_steps"]), default_root_dir=out,
        enable_model_summary=progress, plugins=[AtomicWeightsOnlyCheckpointIO("landmark resume checkpoint")],
    )
    # Resuming reads last.ckpt weights-only (the plugin above), so a tampered file cannot run code.
    trainer.fit(module, datamodule=dm, ckpt_path=last if last.exists() else None, weights_only=True)
    if trainer.global_step < t["max_steps"]:  # no batches: the encoder is as initialised, which is no result
        raise DatasetError(dataset, f"training stopped after {trainer.global_step} of {t['max_steps']} steps",
                           "give the training split more frames than data.batch_size")
    final = out / "landmarks.ckpt"
    # whole or absent, as every checkpoint (AtomicWeightsOnlyCheckpointIO); every rank calls it, rank 0 writes.
    # Weights only: an encoder to ship and load, not a resume point (that is last.ckpt), a third of the size.
    trainer.save_checkpoint(final, weights_only=True)
    return final

