"""The shape every algorithm here shares: a LightningModule that trains from window batches and
acts through a small batched policy interface.

    policy.reset()                           start of an episode batch
    policy.select_action(obs) -> actions     obs: {key: (B, ...)} numpy (or (B, D)); actions (B, A) in [-1, 1]

Observations are normalised with training-split statistics held as buffers, so a checkpoint acts
on raw environment observations. Algorithms are found by name in the registry, iris_vision.algos.ALGOS.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch

from iris_common.files import file_sha256
from iris_vision.algos import algo_class
from iris_vision.data.observations import DERIVED_INPUTS, LANDMARK_KEY, ObsSpec, derive
from landmark.checkpoints import CheckpointError, load_checkpoint

EMBED_ENCODER_MAX_BYTES = 20 * 1024 * 1024


class PolicyModule(L.LightningModule):
    def __init__(self, algo: dict, spec: dict, action_dim: int, env_args: dict):
        super().__init__()
        self.save_hyperparameters()
        self.cfg = algo
        self.spec = ObsSpec(**spec)
        self.action_dim = action_dim
        self.env_args = env_args
        self.register_buffer("obs_mean", torch.zeros(self.spec.dim))
        self.register_buffer("obs_std", torch.ones(self.spec.dim))
        # Several networks train together: the step is written out in each training_step, with one
        # param-grouped Adam so that global_step counts gradient steps (not steps x optimizers).
        self.automatic_optimization = False
        self.encoder_blob: dict | None = None  # the landmark encoder file, for image policies
        self._encoder = None

    @property
    def algo_name(self) -> str:
        """The registry name this policy was built as (load_config records it as algo.name)."""
        return self.cfg["name"]

    # --- data -------------------------------------------------------------------------------
    def fit_stats(self, dm) -> None:
        """Normalisation statistics from the training split (a SequenceDataModule)."""
        mean, std = dm.obs_stats()
        self.obs_mean.copy_(mean)
        self.obs_std.copy_(std)

    def normalize(self, obs: torch.Tensor) -> torch.Tensor:
        return (obs - self.obs_mean) / self.obs_std

    # --- optimisation -----------------------------------------------------------------------
    def param_groups(self) -> list[tuple[torch.nn.Module, float]]:
        raise NotImplementedError

    def configure_optimizers(self):
        groups = [{"params": list(m.parameters()), "lr": float(lr)} for m, lr in self.param_groups()]
        # fused: one kernel per parameter group instead of ~10 small ops per tensor (the per-tensor
        # loop took ~20 % of an IRIS step at robomimic's sizes); the same update to float rounding.
        opt = torch.optim.Adam(groups, fused=bool(self.cfg.get("fused_adam", True)))
        schedule = self.cfg.get("lr_schedule", "constant")
        if schedule == "constant":
            return opt
        if schedule != "cosine":
            raise ValueError(f"algo.lr_schedule={schedule!r}: choose constant or cosine")
        if not self.trainer.max_steps or self.trainer.max_steps < 1:
            raise ValueError(f"algo.lr_schedule=cosine needs train.max_steps > 0 (got {self.trainer.max_steps}): "
                             "the schedule ends there")

        def cosine(step: int) -> float:  # read at every step: a resumed run with more steps stretches it
            return 0.5 * (1.0 + math.cos(math.pi * min(step / self.trainer.max_steps, 1.0)))

        # Every network's rate falls to 0 at the last step, so the final checkpoint, which the protocol
        # tests, is not one draw of a policy still moving at the full rate.
        return {"optimizer": opt, "lr_scheduler": torch.optim.lr_scheduler.LambdaLR(opt, cosine)}

    def precision(self, network: str):
        """Context for one network's forward pass: autocast off (fp32) when `network` is listed in
        algo.fp32_networks, else whatever the Trainer's precision set (bf16-mixed: bf16 matmuls)."""
        if network in (self.cfg.get("fp32_networks") or ()):
            return torch.autocast(self.device.type, enabled=False)
        return contextlib.nullcontext()

    def optimize(self, loss: torch.Tensor) -> None:
        opt = self.optimizers()
        opt.zero_grad(set_to_none=True)
        # Outside autocast, as under automatic optimisation: backward ops keep the dtypes their forward
        # ops ran in (inside it, under bf16-mixed, an fp32 layer's backward matmuls ran in bf16).
        with torch.autocast(self.device.type, enabled=False):
            self.manual_backward(loss)
        opt.step()
        schedule = self.lr_schedulers()  # manual optimisation: Lightning leaves the stepping to us
        if schedule is not None:
            schedule.step()

    # --- acting -----------------------------------------------------------------------------
    def reset(self) -> None:
        """Clear per-episode state (RNN memory, held goals)."""

    def _act(self, obs: torch.Tensor) -> torch.Tensor:
        """Normalised obs (B, D) -> actions (B, A)."""
        raise NotImplementedError

    def flat_obs(self, obs: dict[str, Any] | np.ndarray) -> torch.Tensor:
        """Concatenate the spec's keys (B, D), encoding frames to landmarks when given frames."""
        if not isinstance(obs, dict):
            x = torch.as_tensor(np.asarray(obs), dtype=torch.float32)
        else:
            if self.spec.image and LANDMARK_KEY not in obs:  # image_proprio's low-dim keys stay beside the landmarks
                obs = {**obs, LANDMARK_KEY: self.encoder(obs[f"{self.spec.camera}_image"])}
            for key in [k for k in self.spec.keys if k in DERIVED_INPUTS and k not in obs]:  # as in training (data/sequence.py)
                for needed in DERIVED_INPUTS[key]:
                    if needed not in obs:
                        raise KeyError(f"observation lacks '{needed}' (for '{key}'); this policy observes {self.spec.keys}")
                obs = {**obs, key: derive(key, obs, self.spec.projection)}
            parts = []
            for key, width in zip(self.spec.keys, self.spec.dims):
                if key not in obs:
                    raise KeyError(f"observation lacks '{key}'; this policy observes {self.spec.keys}")
                v = torch.as_tensor(np.asarray(obs[key]) if not torch.is_tensor(obs[key]) else obs[key], dtype=torch.float32)
                v = v.reshape(v.shape[0], -1)
                if v.shape[1] != width:
                    raise ValueError(f"observation '{key}' has width {v.shape[1]}, the policy was trained on {width}")
                parts.append(v)
            x = torch.cat(parts, dim=1)
        if x.ndim != 2 or x.shape[1] != self.spec.dim:
            raise ValueError(f"observation batch has shape {tuple(x.shape)}, expected (B, {self.spec.dim})")
        return x.to(self.obs_mean.device)

    @torch.no_grad()
    def select_action(self, obs: dict[str, Any] | np.ndarray) -> np.ndarray:
        was_training = self.training
        if was_training:  # train()/eval() walk every submodule: not on each step of a rollout, which is in eval mode
            self.eval()
        actions = self._act(self.normalize(self.flat_obs(obs))).float().clamp(-1.0, 1.0)
        if was_training:
            self.train()
        return actions.cpu().numpy()

    # --- the landmark encoder, for image policies --------------------------------------------
    def attach_encoder(self, ckpt_path: str | os.PathLike, expected_sha256: str | None = None) -> None:
        """Remember the encoder checkpoint (path, hash, and its bytes if small) so the policy is self-contained.
        `expected_sha256`: the encoder that made the training landmarks (the dataset records it); any
        other file is refused, as the policy would then act through an encoder it never learnt from."""
        data = Path(ckpt_path).read_bytes()
        sha = hashlib.sha256(data).hexdigest()  # of the very bytes embedded, not a second read of the file
        if expected_sha256 is not None and sha != expected_sha256:
            raise CheckpointError(ckpt_path, f"landmark encoder has sha256 {sha[:12]}..., but the training landmarks were made "
                                  f"by the encoder with sha256 {expected_sha256[:12]}... (the file was replaced after encoding)",
                                  "pass --landmark-ckpt with the encoder the landmarks were made with, or re-encode the "
                                  "dataset with this one (scripts/encode_landmarks.py)")
        self.encoder_blob = {"path": str(ckpt_path), "sha256": sha,
                             "bytes": data if len(data) < EMBED_ENCODER_MAX_BYTES else None}

    @property
    def encoder(self):
        if self._encoder is None:
            from landmark.encoder import LandmarkEncoder  # only image policies need the landmark package

            blob = self.encoder_blob or {"path": self.spec.landmark_ckpt, "sha256": self.spec.landmark_sha256, "bytes": None}
            if blob.get("bytes") is not None:
                check_encoder_blob(blob, "this policy")  # again here: the blob may have been set after loading
                with tempfile.TemporaryDirectory() as d:
                    p = Path(d) / "landmark.ckpt"
                    p.write_bytes(blob["bytes"])
                    self._encoder = LandmarkEncoder.load(p)
            else:
                if not blob.get("path") or not Path(blob["path"]).exists():
                    raise FileNotFoundError(f"landmark encoder checkpoint {blob.get('path')!r} not found and not embedded "
                                            "in the policy")
                if blob.get("sha256") and file_sha256(blob["path"]) != blob["sha256"]:
                    raise ValueError(f"{blob['path']}: sha256 differs from the one the policy was trained with")
                self._encoder = LandmarkEncoder.load(blob["path"])
        return self._encoder

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["landmark_encoder"] = self.encoder_blob
        checkpoint["world_size"] = self.trainer.world_size  # processes that trained it (DDP), for the record

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        self.encoder_blob = checkpoint.get("landmark_encoder")


def check_encoder_blob(blob: dict | None, where: str | os.PathLike) -> None:
    """Refuse an embedded landmark encoder whose bytes do not hash to the sha256 recorded beside them
    (`where`, the checkpoint, names it in the error): the policy would otherwise act through an
    encoder other than the one it was trained on, or one a third party swapped in."""
    if blob is None or blob.get("bytes") is None:
        return
    if not isinstance(blob["bytes"], bytes) or hashlib.sha256(blob["bytes"]).hexdigest() != blob.get("sha256"):
        raise CheckpointError(where, f"the embedded landmark encoder ({blob.get('path')}) does not match its recorded "
                              "sha256: the file was altered or corrupted", "retrain the policy, or copy it again from its source")


POLICY_FIX = "retrain it with scripts/train_iris.py, or copy it again from its source"


def load_policy(path: str | os.PathLike, map_location: str = "cpu") -> PolicyModule:
    """Any algorithm's checkpoint, ready to act (eval mode). Read once, weights-only: a policy file
    from elsewhere cannot run code on load."""
    ckpt = load_checkpoint(path, "policy checkpoint", POLICY_FIX, map_location)
    hp = ckpt.get("hyper_parameters")
    if not isinstance(hp, dict) or not isinstance(hp.get("algo"), dict) or "name" not in hp["algo"] or "state_dict" not in ckpt:
        raise CheckpointError(path, "not a policy checkpoint (no hyper_parameters.algo.name or state_dict)",
                              "pass a policy.ckpt written by scripts/train_iris.py")
    check_encoder_blob(ckpt.get("landmark_encoder"), path)
    # What Lightning's load_from_checkpoint does, on the dict already read (it would read the file again).
    policy = algo_class(hp["algo"]["name"])(**hp)
    policy.on_load_checkpoint(ckpt)
    policy.load_state_dict(ckpt["state_dict"])
    policy.to(map_location)
    policy.eval()
    return policy
