"""Trainer plumbing: checkpoints written under a temporary name, a periodic evaluator hook, and a
stop at the first step boundary after SIGINT/SIGTERM."""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import lightning as L
from lightning.pytorch.utilities.exceptions import SIGTERMException

from iris_common.files import atomic_output
from iris_vision import interrupts
from landmark.checkpoints import WeightsOnlyCheckpointIO


class AtomicCheckpointIO(WeightsOnlyCheckpointIO):
    """An interrupted save never leaves a truncated checkpoint: write `<name>.partial`, then rename.
    Loads (resuming) are weights-only and saves keep plain hyper-parameters (WeightsOnlyCheckpointIO)."""

    def save_checkpoint(self, checkpoint: dict[str, Any], path, storage_options: Any | None = None) -> None:
        with atomic_output(path) as tmp:
            super().save_checkpoint(checkpoint, tmp, storage_options)


Evaluate = Callable[[str], dict[str, float]]


class EvalCallback(L.Callback):
    """Every `every_n_steps` gradient steps: save `eval/step_<k>.ckpt`, call `evaluate(path)` (any
    function returning a dict of floats, e.g. rollout success), log its numbers and keep the best
    checkpoint by `metric` as `best.ckpt` beside it."""

    def __init__(self, evaluate: Evaluate, every_n_steps: int, dirpath: str | os.PathLike, metric: str = "success_rate",
                 mode: str = "max"):
        if every_n_steps <= 0:
            raise ValueError("every_n_steps must be positive")
        self.evaluate, self.every, self.dir = evaluate, every_n_steps, Path(dirpath)
        self.metric, self.sign = metric, 1.0 if mode == "max" else -1.0
        self.best: float | None = None
        self.best_step: int | None = None
        self.history: list[dict[str, float]] = []

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs, batch, batch_idx: int) -> None:
        step = trainer.global_step
        if step == 0 or step % self.every:
            return
        path = self.dir / f"step_{step}.ckpt"
        trainer.save_checkpoint(path, weights_only=False)  # every rank (it waits for all), rank 0 writes
        if not trainer.is_global_zero:  # under DDP rank 0 alone evaluates; the others wait at the next step's gradients
            return
        scores = {k: float(v) for k, v in self.evaluate(str(path)).items()}
        if self.metric not in scores:
            raise KeyError(f"evaluate() returned {sorted(scores)}, which lacks the metric {self.metric!r}")
        self.history.append({"step": step, **scores})
        if trainer.logger is not None:
            trainer.logger.log_metrics({f"eval/{k}": v for k, v in scores.items()}, step=step)
        if self.best is None or self.sign * scores[self.metric] > self.sign * self.best:
            self.best, self.best_step = scores[self.metric], step
            with atomic_output(self.dir / "best.ckpt") as tmp:
                shutil.copyfile(path, tmp)

    def state_dict(self) -> dict[str, Any]:
        return {"best": self.best, "best_step": self.best_step, "history": self.history}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.best, self.best_step = state_dict["best"], state_dict["best_step"]
        self.history = list(state_dict["history"])


class SaveOnInterrupt(L.Callback):
    """Under interrupts.deferred(): at the first step boundary after SIGINT or SIGTERM, save `last`
    (what --resume continues from) and raise Interrupted, so that no step is lost or half-saved.
    Lightning's own SIGTERM stop (SIGTERMException, raised once a step's callbacks are done) saves
    it too. Put it before EvalCallback: an interruption inside a training-time evaluation saves
    nothing, so that the resumed run evaluates that checkpoint again rather than skipping it."""

    def __init__(self, last: str | os.PathLike):
        self.last = Path(last)

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs, batch, batch_idx: int) -> None:
        if interrupts.pending():
            trainer.save_checkpoint(self.last, weights_only=False)  # the full state: --resume needs the optimizers'
            interrupts.check()

    def on_exception(self, trainer: L.Trainer, pl_module: L.LightningModule, exception: BaseException) -> None:
        if isinstance(exception, SIGTERMException):
            trainer.save_checkpoint(self.last, weights_only=False)
