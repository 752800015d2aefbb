"""Checkpoints read without running code, and written so that they can be read that way.

A .ckpt file is a pickle, and unpickling a file in full calls whatever functions it names: a
downloaded policy.ckpt could create or delete files the moment it is opened. Every load in both
packages (policies, resumed runs, landmark encoders, Lightning's own loads via
`WeightsOnlyCheckpointIO`) therefore goes through `load_checkpoint`, which unpickles weights only
(tensors, dicts, lists, tuples, str, numbers, bytes, None) and refuses anything else without
running it. A truncated or corrupt file becomes one line naming the file and the fix, rather than
an unpickling traceback.

It lives in landmark/ because that is the lower package: iris_vision imports landmark, never the
other way round.
"""

from __future__ import annotations

import dataclasses
import os
import pickle
import re
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.plugins.io import TorchCheckpointIO

# Lightning writes a module's and a datamodule's init arguments under these keys.
HPARAMS_KEYS = ("hyper_parameters", "datamodule_hyper_parameters")
_PLAIN_SCALARS = (bool, int, float, str, bytes)


def step_checkpoints(dirpath: str | os.PathLike, filename: str, every_n_steps: int) -> ModelCheckpoint:
    """Both trainers' checkpointing: DIR/<filename>.ckpt every `every_n_steps` steps, all kept, and DIR/last.ckpt,
    which resuming reads. Never last-v1.ckpt: in a moved or copied run directory Lightning no longer knows
    last.ckpt as its own and would write beside it, so that the next resume went back to the copied step."""
    return ModelCheckpoint(dirpath=dirpath, filename=filename, every_n_train_steps=every_n_steps, save_top_k=-1,
                           save_last=True, auto_insert_metric_name=False, enable_version_counter=False)


class CheckpointError(ValueError):
    """A checkpoint that cannot be used, phrased on one line: the file, what is wrong, and the fix.

    A ValueError, so that the scripts' usual `error: ...` handling reports it."""

    def __init__(self, path: str | os.PathLike, problem: str, fix: str):
        super().__init__(f"{path}: {problem}; fix: {fix}")


def load_checkpoint(path: str | os.PathLike, what: str = "checkpoint",
                    fix: str = "use a checkpoint written by this project's scripts, or write it again",
                    map_location: Any = "cpu") -> dict:
    """`torch.load(path, weights_only=True)` with one-line errors. `what` names the kind of file in
    messages ("policy checkpoint"); `fix` says how to get a good one."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such {what}; fix: {fix}")
    try:
        with warnings.catch_warnings():  # torch warns about a plain pickle's protocol before refusing it: noise here
            warnings.filterwarnings("ignore", message="Detected pickle protocol")
            ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as e:
        named = re.search(r"Unsupported global: GLOBAL (\S+)", str(e))
        if named:  # the file names a Python object to call or build: exactly what a weights-only load refuses
            raise CheckpointError(path, f"refused to load this {what}: it names the Python object {named[1]}, which a "
                                  "checkpoint of weights never needs (nothing in the file was run)",
                                  f"do not use this file; {fix}") from None
        detail = re.search(r"WeightsUnpickler error:\s*(\S[^\n]*)", str(e))  # e.g. a plain pickle's "Unsupported operand"
        raise CheckpointError(path, f"{what} is truncated or corrupt "
                              f"({detail[1].strip() if detail else _first_sentence(e)}; nothing in the file was run)",
                              fix) from None
    # Broad on purpose: torch reports a damaged file as whatever its reader hit first, a truncated zip
    # (RuntimeError), an empty file (EOFError), other bytes (KeyError, ...); each means the same to the user.
    except Exception as e:  # noqa: BLE001
        raise CheckpointError(path, f"{what} is truncated or corrupt ({type(e).__name__}: {_first_sentence(e)})", fix) from None
    if not isinstance(ckpt, dict):
        raise CheckpointError(path, f"not a {what}: it holds a {type(ckpt).__name__}, not a checkpoint dict", fix)
    return ckpt


def _first_sentence(e: BaseException) -> str:
    """The first sentence of an exception's message: torch's go on for a paragraph."""
    text = " ".join(str(e).split())
    return (text.split(". ")[0] if text else "no message")[:120]


def plain(value: Any, where: str = "hyper_parameters") -> Any:
    """`value` as data a weights-only load can read: paths become str, dataclasses dicts, numpy values
    Python numbers or lists, dict/list subclasses their base type. Anything else is a TypeError
    naming where it sits, at save time, rather than a checkpoint nobody can load."""
    if value is None or type(value) in _PLAIN_SCALARS or isinstance(value, torch.Tensor):
        return value
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return plain(dataclasses.asdict(value), where)
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, dict):
        return {plain(k, where): plain(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        items = [plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
        return items if isinstance(value, list) else tuple(items)
    raise TypeError(f"{where} is a {type(value).__module__}.{type(value).__qualname__}, which a weights-only load cannot "
                    "read; pass plain data (dict, list, str, number, bool, None, tensor) instead")


class WeightsOnlyCheckpointIO(TorchCheckpointIO):
    """Lightning's checkpoint reader and writer (Trainer(plugins=[...])): saves with plain
    hyper-parameters, and loads (Trainer.fit(ckpt_path=...)) through `load_checkpoint`, weights only
    whatever `weights_only` Lightning passes. Local files only."""

    def __init__(self, what: str = "checkpoint", fix: str = "resume from an earlier checkpoints/step_*.ckpt (copy it over "
                 "last.ckpt), or delete last.ckpt to start afresh"):
        super().__init__()
        self.what, self.fix = what, fix

    def save_checkpoint(self, checkpoint: dict[str, Any], path, storage_options: Any | None = None) -> None:
        for key in HPARAMS_KEYS:
            if key in checkpoint:
                checkpoint[key] = plain(checkpoint[key], key)
        super().save_checkpoint(checkpoint, path, storage_options)

    def load_checkpoint(self, path, map_location: Callable | Any = None, weights_only: bool | None = None) -> dict[str, Any]:
        # map_location None, as Lightning's own default: tensors return to the device they were saved from
        return load_checkpoint(path, self.what, self.fix, map_location)


class AtomicWeightsOnlyCheckpointIO(WeightsOnlyCheckpointIO):
    """WeightsOnlyCheckpointIO whose saves are whole or absent: written as `<path>.partial` and renamed
    when complete. A save the disk refuses (full, read-only, over the file-size limit) leaves nothing
    behind (a truncated last.ckpt would be refused on resume) and is a CheckpointError naming the file."""

    def save_checkpoint(self, checkpoint: dict[str, Any], path, storage_options: Any | None = None) -> None:
        path = Path(path)
        tmp = path.with_name(path.name + ".partial")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            super().save_checkpoint(checkpoint, tmp, storage_options)
            os.replace(tmp, path)
        except BaseException as e:
            tmp.unlink(missing_ok=True)
            if isinstance(e, (OSError, RuntimeError)):  # torch.save reports a refused write as a RuntimeError
                raise CheckpointError(path, f"could not be written ({type(e).__name__}: {_first_line(e)})",
                                      "free disk space or raise the file-size limit (ulimit -f), then rerun to resume") from None
            raise


def _first_line(e: BaseException) -> str:
    return (str(e).splitlines() or [""])[0][:120]
