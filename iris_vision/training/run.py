"""One training run, from a merged config to a run directory:

    DIR/config.yaml          the merged config (as run)
    DIR/logs/version_<k>/    metrics.csv (losses, eval/* numbers, by step) and hparams.yaml; k counts resumes
    DIR/checkpoints/         step_<k>.ckpt every train.ckpt_every steps, last.ckpt (for --resume)
    DIR/eval/                checkpoints scored by the evaluator, best.ckpt
    DIR/policy.ckpt          the final policy
"""

from __future__ import annotations

import dataclasses
import os
import signal
import sys
import warnings
from pathlib import Path

import lightning as L
import torch
from lightning.pytorch.loggers import CSVLogger
from lightning.pytorch.utilities.exceptions import SIGTERMException

from iris_common.config import save_yaml
from iris_common.files import check_new_output, file_sha256, output_lock
from iris_common.precision import resolve_precision
from iris_vision import interrupts
from iris_vision.algos import PolicyModule, algo_class
from iris_vision.algos.base import check_encoder_blob
from iris_vision.cli import config_below_minimum
from iris_vision.data.checks import check_action_width, check_frames_upright
from iris_vision.data.observations import IMAGE_MODES, ObsSpec
from iris_vision.data.robomimic_hdf5 import DatasetError, open_dataset
from iris_vision.data.sequence import DataConfig, SequenceDataModule
from iris_vision.training.callbacks import AtomicCheckpointIO, EvalCallback, Evaluate, SaveOnInterrupt
from landmark.checkpoints import CheckpointError, load_checkpoint, step_checkpoints
from landmark.distributed import is_ddp_worker
from landmark.progress import lightning_progress

RESUME_FIX = ("resume from an earlier checkpoint (copy checkpoints/step_<k>.ckpt over checkpoints/last.ckpt), "
              "or start a fresh run in another --out")


def seq_length(algo: dict) -> int:
    """Window length: the RNN/IRIS horizon, or the n-step transition, whichever is longer."""
    return max(int(algo.get("horizon", 1)), int(algo.get("critic", {}).get("n_step", 1)))


def check_landmark_ckpt_matches_dataset(dataset: str | os.PathLike, landmark_ckpt: str | os.PathLike) -> None:
    """--landmark-ckpt must be the encoder that made the dataset's stored landmarks, when the dataset
    records one (data.attrs['landmark_ckpt_sha256']): otherwise the policy would embed an encoder
    other than the one behind the landmarks it is read beside."""
    with open_dataset(dataset) as f:
        recorded = f["data"].attrs.get("landmark_ckpt_sha256")
    if recorded is None:
        return
    recorded = recorded.decode() if isinstance(recorded, bytes) else str(recorded)
    given = file_sha256(landmark_ckpt)
    if given != recorded:
        raise DatasetError(dataset, f"its landmarks were made by the encoder with sha256 {recorded[:12]}..., but "
                           f"--landmark-ckpt {landmark_ckpt} has sha256 {given[:12]}...",
                           "pass --landmark-ckpt with the encoder recorded in data.attrs['landmark_ckpt'], or leave "
                           "--landmark-ckpt out to train on the stored landmarks", key="data.attrs/landmark_ckpt_sha256")


def check_resume_checkpoint(ckpt: dict, last: Path, spec: ObsSpec, dataset: str | os.PathLike) -> None:
    """Before Lightning restores from last.ckpt (`ckpt`, already read weights-only): it must observe
    what the data holds and, for image runs, come from the encoder that made the data's landmarks,
    since restoring puts the checkpoint's embedded encoder into the policy."""
    hp = ckpt.get("hyper_parameters")
    if not isinstance(hp, dict) or not isinstance(hp.get("spec"), dict):
        raise CheckpointError(last, "not a policy training checkpoint (no hyper_parameters.spec)", RESUME_FIX)
    saved = ObsSpec(**hp["spec"])
    saved.check_matches(spec, dataset)
    blob = ckpt.get("landmark_encoder")
    check_encoder_blob(blob, last)
    fix = "resume with the dataset (and --landmark-ckpt) the run was started with, or start a fresh run"
    if spec.landmark_sha256 is None:  # low-dim data, or landmarks of an unrecorded encoder: nothing to compare
        return
    if saved.landmark_sha256 is not None and saved.landmark_sha256 != spec.landmark_sha256:
        raise CheckpointError(last, f"it was trained on landmarks of the encoder with sha256 {saved.landmark_sha256[:12]}..., "
                              f"this dataset's come from the encoder with sha256 {spec.landmark_sha256[:12]}...", fix)
    if blob is not None and blob.get("sha256") != spec.landmark_sha256:
        raise CheckpointError(last, f"its embedded landmark encoder has sha256 {str(blob.get('sha256'))[:12]}..., but this "
                              f"dataset's landmarks come from the encoder with sha256 {spec.landmark_sha256[:12]}...", fix)


def intra_op_threads(t: dict) -> int:
    """torch threads for training: train.num_threads, or with null torch's own default (every physical
    core, or OMP_NUM_THREADS), shared out among the processes of a CPU DDP run (oversubscribed cores
    run ~3x slower)."""
    if t["num_threads"] is not None:
        return int(t["num_threads"])
    cpu_processes = int(t["devices"]) if t["strategy"] == "ddp" and t["accelerator"] == "cpu" else 1
    return max(1, torch.get_num_threads() // cpu_processes)


def train(cfg: dict, dataset: str | os.PathLike, out: str | os.PathLike, obs_mode: str = "low_dim",
          landmark_ckpt: str | os.PathLike | None = None, resume: bool = False, evaluate: Evaluate | None = None,
          progress: bool = True, extra_callbacks: list[L.Callback] = ()) -> PolicyModule:
    """Train into the run directory `out` (which must not be a file, the dataset say), holding OUT.lock
    meanwhile so that a second run on the same directory stops at once. With train.eval_every > 0,
    `evaluate(checkpoint path) -> metrics` scores the periodic checkpoints (eval.evaluate.rollout_evaluator
    is the closed-loop one); training knows no evaluator of its own. Under DDP (train.strategy,
    train.devices) the ranks other than 0 train beside it and leave the directory to rank 0."""
    bad = config_below_minimum(cfg, {"train.batch_size": 1, "train.max_steps": 1, "train.ckpt_every": 1, "train.log_every": 1,
                                     "train.eval_every": 0, "train.num_threads": 1})
    if bad:
        raise ValueError(bad)
    if int(cfg["train"]["eval_every"]) > 0 and evaluate is None:
        raise ValueError(f"train.eval_every is {cfg['train']['eval_every']}, and no evaluate= function scores the checkpoints; "
                         "pass one (e.g. iris_vision.eval.evaluate.rollout_evaluator(cfg)), or set train.eval_every=0")
    if is_ddp_worker():  # rank 0 checked the directory, holds its lock and wrote its config
        return _train(cfg, dataset, Path(out), obs_mode, landmark_ckpt, resume, evaluate, progress, extra_callbacks,
                      worker=True)
    out = check_new_output(out, inputs=[dataset], directory=True)
    with output_lock(out):
        return _train(cfg, dataset, out, obs_mode, landmark_ckpt, resume, evaluate, progress, extra_callbacks)


def _train(cfg: dict, dataset: str | os.PathLike, out: Path, obs_mode: str, landmark_ckpt: str | os.PathLike | None,
           resume: bool, evaluate: Evaluate | None, progress: bool, extra_callbacks: list[L.Callback],
           worker: bool = False) -> PolicyModule:
    landmark_ckpt = None if landmark_ckpt is None else str(landmark_ckpt)  # a str in the hparams: weights_only loads refuse Paths
    last = out / "checkpoints" / "last.ckpt"
    if worker:  # the decision rank 0 took (the config it wrote is this run's, not an earlier one)
        resume = resume and last.exists()
    elif (out / "config.yaml").exists() and not _has_progress(out):
        # A start that died before its first checkpoint (kill -9, OOM) left its config and no step:
        # nothing to resume and nothing to keep, so a rerun, with or without --resume, starts it again.
        print(f"{out}: the earlier start saved no checkpoint; starting the run again from step 0", file=sys.stderr)
        resume = False
    elif resume and not last.exists():
        raise FileNotFoundError(f"{last}: nothing to resume (no last checkpoint); start without --resume")
    elif not resume and (out / "config.yaml").exists():
        raise FileExistsError(f"{out} already holds a run; pass --resume to continue it, or choose another --out")
    # Read (weights-only) before the data load, so that a bad last.ckpt fails at once; compared below.
    resumed = load_checkpoint(last, "resume checkpoint", RESUME_FIX) if resume else None
    t = cfg["train"]
    precision = resolve_precision(t["precision"], devices(t)["accelerator"], "train.precision")  # before the data load
    torch.set_num_threads(intra_op_threads(t))
    L.seed_everything(int(t["seed"]), workers=True, verbose=False)

    encoder = None
    if obs_mode in IMAGE_MODES and landmark_ckpt is not None:
        from landmark.encoder import LandmarkEncoder  # only image runs need the landmark package

        check_landmark_ckpt_matches_dataset(dataset, landmark_ckpt)
        encoder = LandmarkEncoder.load(landmark_ckpt)
        check_frames_upright(dataset, encoder.camera)  # flipped frames would train on garbage codes
    dm = SequenceDataModule(DataConfig(path=str(dataset), obs_mode=obs_mode, obs_keys=cfg["data"]["obs_keys"],
                                       filter_key=cfg["data"]["filter_key"], seq_length=seq_length(cfg["algo"]),
                                       batch_size=int(t["batch_size"]), seed=int(t["seed"]), landmark_ckpt=landmark_ckpt,
                                       pad_end=bool(cfg["data"]["pad_end"])), encoder)
    # Here, not as an error in every episode of the first evaluation.
    check_action_width(dataset, dm.env_args, dm.seq.action_dim)
    if resumed is not None:
        check_resume_checkpoint(resumed, last, dm.spec, dataset)

    model = algo_class(cfg["algo"]["name"])(algo=cfg["algo"], spec=dm.spec.to_dict(), action_dim=dm.seq.action_dim,
                                            env_args=dm.env_args)
    model.fit_stats(dm)
    if obs_mode in IMAGE_MODES and (landmark_ckpt or dm.spec.landmark_ckpt):
        ckpt = Path(landmark_ckpt or dm.spec.landmark_ckpt)
        if ckpt.exists():
            model.attach_encoder(ckpt, dm.spec.landmark_sha256)
        elif dm.spec.landmark_sha256 is None:
            raise DatasetError(dataset, f"names landmark checkpoint {ckpt}, which does not exist",
                               "pass --landmark-ckpt with the encoder the landmarks were made with",
                               key="data.attrs/landmark_ckpt")
    if not worker:
        save_yaml(cfg, out / "config.yaml")

    callbacks: list[L.Callback] = [
        RankSeededBatches(),
        SaveOnInterrupt(last),  # first: a signal stops training before a long training-time evaluation starts
        step_checkpoints(out / "checkpoints", "step_{step}", int(t["ckpt_every"])),
        *extra_callbacks,
    ]
    callbacks += lightning_progress(progress, refresh_rate=max(1, int(t["log_every"])))  # a line per 30 s in a log file
    if int(t["eval_every"]) > 0:
        callbacks.append(EvalCallback(evaluate, int(t["eval_every"]), out / "eval"))
    # Checkpoints hold the state after each step, which is what resuming needs.
    warnings.filterwarnings("ignore", message=".*no pre-optimization state was saved.*")
    trainer = L.Trainer(
        max_steps=int(t["max_steps"]), precision=precision, **devices(t),
        logger=CSVLogger(out, name="logs"), log_every_n_steps=int(t["log_every"]), callbacks=callbacks,
        plugins=[AtomicCheckpointIO()], enable_progress_bar=progress, enable_model_summary=False,
        num_sanity_val_steps=0, limit_val_batches=0,
    )
    try:
        # SIGINT/SIGTERM wait for the end of the step: SaveOnInterrupt saves last.ckpt there and raises
        # Interrupted, which --resume continues from. A signal after the last step stops after policy.ckpt.
        with interrupts.deferred():
            # Lightning reads last.ckpt through AtomicCheckpointIO, weights-only whatever this says; said anyway.
            trainer.fit(model, datamodule=dm, ckpt_path=str(last) if resume else None, weights_only=True)
            # weights only: acting needs no optimizer state (resuming uses last.ckpt), and it halves the file
            trainer.save_checkpoint(out / "policy.ckpt", weights_only=True)
    except SIGTERMException:  # Lightning's own stop on SIGTERM (SaveOnInterrupt saved last.ckpt): say interrupted
        raise interrupts.Interrupted(signal.SIGTERM) from None
    return model


def devices(t: dict) -> dict:
    """The Trainer's device settings from the `train` section: one CPU process unless train.strategy /
    train.devices / train.num_nodes say otherwise (ddp on CPU uses gloo; configs saved before lack the keys)."""
    return {"accelerator": t.get("accelerator", "cpu"), "devices": t.get("devices", 1), "strategy": t.get("strategy", "auto"),
            "num_nodes": int(t.get("num_nodes", 1))}


class RankSeededBatches(L.Callback):
    """Under DDP each rank draws its own batches: the data module's batch stream is seeded by
    data seed and step, the same on every rank, so ranks other than 0 offset the seed by their rank
    (rank 0, and so a one-process run, keeps its stream). Gradients are averaged over the ranks:
    train.batch_size is per process, the batch of one optimizer step is devices x num_nodes x it."""

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        dm = trainer.datamodule
        if trainer.global_rank > 0 and dm is not None and hasattr(dm, "cfg"):
            dm.cfg = dataclasses.replace(dm.cfg, seed=dm.cfg.seed + 7919 * trainer.global_rank)


def _has_progress(out: Path) -> bool:
    """Whether a run directory holds any checkpoint: one to resume, or the finished policy."""
    return (out / "policy.ckpt").exists() or any((out / "checkpoints").glob("*.ckpt"))
