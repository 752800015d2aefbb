"""Length-T windows over robomimic-layout files, resident in memory as tensors.

Each demo of N steps contributes its N+1 observations s_0..s_N (s_N is `next_obs[N-1]` when the
file has next_obs, else s_{N-1} repeated, robomimic's end padding) and its N actions, rewards and
dones. A window starting at t holds s_t..s_{t+T} (the last is the goal s_g = s_{t+T}) and
a_t..a_{t+T-1}. With `pad_end` (the default, robomimic's pad_seq_length) a window starts at every
step t = 0..N-1, and the steps past the demo's end are padded: observations repeat s_N, actions
repeat a_{N-1}, and reward, done and mask are 0. Without it starts run over 0..N-T only; a demo
shorter than T then gives one window, padded the same way.

Batches are gathered with tensor indexing from one random draw: no per-sample Python.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import h5py
import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, IterableDataset

from iris_common.files import file_sha256
from iris_vision.data.observations import (
    DERIVED_INPUTS,
    IMAGE_MODES,
    LANDMARK_KEY,
    RELATIVE_KEY,
    ObsSpec,
    codes_stored_by,
    default_obs_keys,
    derive,
    eef_projection,
    mode_keys,
    read_keys,
)
from iris_vision.data.robomimic_hdf5 import (
    DatasetError,
    demo_names,
    listing,
    missing_demos,
    open_dataset,
    read,
    read_env_args,
    read_masks,
)


@dataclass
class Sequences:
    """All demos of one split, concatenated. Row i of `obs` is an observation; a demo d owns rows
    obs_start[d] .. obs_start[d] + length[d] (inclusive: N+1 rows) and action rows
    act_start[d] .. act_start[d] + length[d] - 1."""

    obs: torch.Tensor  # (sum(N+1), D) float32
    actions: torch.Tensor  # (sum(N), A) float32
    rewards: torch.Tensor  # (sum(N),)
    dones: torch.Tensor  # (sum(N),)
    lengths: torch.Tensor  # (num_demos,) int64
    obs_start: torch.Tensor
    act_start: torch.Tensor
    names: list[str] = field(default_factory=list)

    @property
    def action_dim(self) -> int:
        return int(self.actions.shape[1])


def split_names(f: h5py.File, path: str | os.PathLike, filter_key: str | None) -> list[str]:
    if filter_key is None:
        return demo_names(f)
    masks = read_masks(f)
    if filter_key not in masks:
        raise DatasetError(path, f"has no filter key '{filter_key}' (it has: {sorted(masks) or 'none'})",
                           "pick one of those with --filter-key, or --filter-key none for all demos", key=f"mask/{filter_key}")
    missing = missing_demos(f, masks[filter_key])
    if missing:  # opening the file only warned about it; the split asked for must be whole
        raise DatasetError(path, f"names demos the file lacks ({listing(missing)})",
                           "pick a filter key whose demos are all present with --filter-key (or none for all demos), "
                           "or rebuild this mask: robomimic's dataset_states_to_obs.py --n K copies the full file's masks",
                           key=f"mask/{filter_key}")
    return masks[filter_key]


def _final_obs(g: h5py.Group, key: str, rows: np.ndarray) -> np.ndarray:
    """s_N: the observation after the last action (next_obs when stored, else s_{N-1} repeated)."""
    if "next_obs" in g and key in g["next_obs"]:
        return read(g["next_obs"][key], -1)
    return rows[-1]


def _read_obs(g: h5py.Group, path, name: str, key: str, mode: str = "low_dim") -> np.ndarray:
    if "obs" not in g or key not in g["obs"]:
        if key == LANDMARK_KEY:
            fix = "encode the frames first (obs/landmarks) or pass --landmark-ckpt"
        elif mode in IMAGE_MODES:  # an image mode reads only landmarks and the robot's proprioception from a file
            proprio = [k for k in mode_keys(mode) if k not in (LANDMARK_KEY, RELATIVE_KEY)]
            fix = (f"--obs {mode} needs the robot's proprioception {proprio} beside the frames: render "
                   "from a file that stores them (scripts/render_images.py keeps every obs key), or train with --obs image")
        else:
            fix = "choose keys the file has with --set data.obs_keys=[...]"
        have = sorted(g["obs"].keys()) if "obs" in g else []
        raise DatasetError(path, f"has no observation '{key}' (it has: {have})", fix, demo=name, key=f"obs/{key}")
    rows = read(g["obs"][key])
    rows = rows.reshape(len(rows), -1).astype(np.float32)
    return np.concatenate([rows, _final_obs(g, key, rows).reshape(1, -1).astype(np.float32)])


FrameEncoder = Callable[[np.ndarray], torch.Tensor]


def _encode_frames(g: h5py.Group, path, name: str, camera: str, encoder: FrameEncoder, chunk: int = 256) -> np.ndarray:
    key = f"{camera}_image"
    if "obs" not in g or key not in g["obs"]:
        raise DatasetError(path, f"has no frames '{key}' to encode", f"render them: scripts/render_images.py --camera {camera}",
                           demo=name, key=f"obs/{key}")
    frames = g["obs"][key]
    # The encoder reads float frames as [0, 1]: floats in 0-255 would train on garbage codes (as encode_landmarks).
    if frames.dtype != np.uint8:
        raise DatasetError(path, f"frames are {frames.dtype}, not uint8 (0-255)",
                           "store frames as uint8, as scripts/render_images.py writes them", demo=name, key=f"obs/{key}")
    out = [encoder(read(frames, np.s_[i:i + chunk])).detach().float().cpu().numpy() for i in range(0, len(frames), chunk)]
    last = read(g["next_obs"][key], np.s_[-1:]) if "next_obs" in g and key in g["next_obs"] else read(frames, np.s_[-1:])
    out.append(encoder(last).detach().float().cpu().numpy())
    return np.concatenate(out).astype(np.float32)


def load_sequences(
    path: str | os.PathLike,
    spec_keys: list[str],
    filter_key: str | None,
    encoder: FrameEncoder | None = None,
    camera: str | None = None,
    mode: str = "low_dim",
    projection: np.ndarray | None = None,
) -> tuple[Sequences, list[int], dict]:
    """Read a split into tensors. Returns the sequences, each key's width, and the file's env_args.
    With `encoder`, the landmark key is computed from `obs/<camera>_image` instead of read; derived keys
    (observations.DERIVED_INPUTS) from their inputs, RELATIVE_KEY with the camera's `projection`.
    `mode` (the observation mode) only shapes the fix a missing key's error suggests."""
    with open_dataset(path) as f:
        env_args = read_env_args(f)
        names = split_names(f, path, filter_key)
        if not names:
            raise DatasetError(path, f"filter key '{filter_key}' lists no demos", "choose another --filter-key",
                               key=f"mask/{filter_key}")
        obs_rows, acts, rews, dones, lengths, dims = [], [], [], [], [], None
        stored = read_keys(spec_keys)  # a derived key (DERIVED_INPUTS) is computed from what it is made of
        for name in names:
            g = f["data"][name]
            rows = {k: _encode_frames(g, path, name, camera, encoder) if (encoder is not None and k == LANDMARK_KEY)
                    else _read_obs(g, path, name, k, mode) for k in stored}
            rows.update({k: derive(k, rows, projection) for k in spec_keys if k in DERIVED_INPUTS})
            parts = [rows[k] for k in spec_keys]
            widths = [p.shape[1] for p in parts]
            if dims is None:
                dims = widths
            elif widths != dims:
                bad = next(k for k, a, b in zip(spec_keys, widths, dims) if a != b)
                raise DatasetError(path, f"observation width {widths[spec_keys.index(bad)]} differs from earlier demos' "
                                   f"{dims[spec_keys.index(bad)]}",
                                   "every demo must store the same observation shapes", demo=name, key=f"obs/{bad}")
            n = len(g["actions"])
            obs_rows.append(np.concatenate(parts, axis=1))
            acts.append(read(g["actions"]).astype(np.float32).reshape(n, -1))
            rews.append(read(g["rewards"]).astype(np.float32) if "rewards" in g else np.zeros(n, np.float32))
            dones.append(read(g["dones"]).astype(np.float32) if "dones" in g else np.zeros(n, np.float32))
            lengths.append(n)
    lengths_t = torch.tensor(lengths, dtype=torch.int64)
    zero = torch.zeros(1, dtype=torch.int64)
    seq = Sequences(
        obs=torch.from_numpy(np.concatenate(obs_rows)), actions=torch.from_numpy(np.concatenate(acts)),
        rewards=torch.from_numpy(np.concatenate(rews)), dones=torch.from_numpy(np.concatenate(dones)),
        lengths=lengths_t, obs_start=torch.cat([zero, (lengths_t + 1).cumsum(0)[:-1]]),
        act_start=torch.cat([zero, lengths_t.cumsum(0)[:-1]]), names=list(names),
    )
    return seq, dims, env_args


class WindowSampler:
    """Random length-T windows of a `Sequences`, gathered in one indexing operation per field.

    `pad_end` (robomimic's pad_seq_length): a window starts at every step, and those that run past
    the demo's end are padded (masked steps, the last state repeated). Without it windows start at
    0..N-T only, and an n-step value backup then bootstraps from the last n-1 states of each demo
    without ever training on them, so the success reward at the end does not propagate."""

    def __init__(self, seq: Sequences, seq_length: int, pad_end: bool = True):
        self.seq = seq
        self.T = seq_length
        # every step, or starts 0..N-T (one padded window for a demo shorter than T)
        num_starts = seq.lengths if pad_end else (seq.lengths - seq_length).clamp(min=0) + 1
        self.start_demo = torch.repeat_interleave(torch.arange(len(seq.lengths)), num_starts)
        self.start_t = torch.cat([torch.arange(int(k)) for k in num_starts])

    def __len__(self) -> int:
        return len(self.start_t)

    def window(self, index: torch.Tensor) -> dict[str, torch.Tensor]:
        """Windows number `index` (B,): obs (B, T+1, D), actions (B, T, A), rewards/dones/mask (B, T)."""
        s = self.seq
        d, t = self.start_demo[index], self.start_t[index]
        n = s.lengths[d].unsqueeze(1)
        k = torch.arange(self.T + 1).unsqueeze(0)
        obs_idx = s.obs_start[d].unsqueeze(1) + torch.minimum(t.unsqueeze(1) + k, n)
        steps = t.unsqueeze(1) + k[:, :-1]
        mask = (steps < n).float()
        act_idx = s.act_start[d].unsqueeze(1) + torch.minimum(steps, n - 1)
        return {
            "obs": s.obs[obs_idx], "actions": s.actions[act_idx],
            "rewards": s.rewards[act_idx] * mask, "dones": s.dones[act_idx] * mask, "mask": mask,
        }

    def sample(self, batch_size: int, generator: torch.Generator) -> dict[str, torch.Tensor]:
        return self.window(torch.randint(len(self), (batch_size,), generator=generator))


class _Batches(IterableDataset):
    """An endless stream of random batches; training length is the Trainer's max_steps."""

    def __init__(self, sampler: WindowSampler, batch_size: int, seed: int):
        self.sampler, self.batch_size = sampler, batch_size
        self.generator = torch.Generator().manual_seed(seed)

    def __iter__(self) -> Iterator[dict[str, torch.Tensor]]:
        while True:
            yield self.sampler.sample(self.batch_size, self.generator)


@dataclass
class DataConfig:
    path: str
    obs_mode: str = "low_dim"
    obs_keys: list[str] | None = None
    filter_key: str | None = "train"
    seq_length: int = 10
    batch_size: int = 100
    seed: int = 0
    landmark_ckpt: str | None = None
    pad_end: bool = True  # windows start at every step, padded past the demo's end (WindowSampler)


class SequenceDataModule(L.LightningDataModule):
    """Loads the split once (in __init__, so the spec and statistics exist before the model is
    built) and serves random windows."""

    def __init__(self, cfg: DataConfig, encoder=None):
        super().__init__()
        self.cfg = cfg
        with open_dataset(cfg.path) as f:
            env_args = read_env_args(f)
            data_attrs = dict(f["data"].attrs)
            first = f["data"][demo_names(f)[0]]
            stored_keys = list(first["obs"].keys()) if "obs" in first else []
        camera = image_size = ckpt = sha = render = None
        keys = mode_keys(cfg.obs_mode)  # raises for an unknown mode
        if cfg.obs_mode in IMAGE_MODES:
            render = json.loads(data_attrs["render_spec"]) if "render_spec" in data_attrs else None
            if encoder is not None:
                camera, image_size = encoder.camera, int(encoder.image_size)
                ckpt, sha = cfg.landmark_ckpt, file_sha256(cfg.landmark_ckpt)
            else:  # landmarks stored by the encode step: the encoder's identity and the frames' come from the file
                ckpt, sha = data_attrs.get("landmark_ckpt"), data_attrs.get("landmark_ckpt_sha256")
                camera = data_attrs.get("landmark_camera") or (render or {}).get("camera")
                image_size = (render or {}).get("size")
        else:
            keys = list(cfg.obs_keys or default_obs_keys(env_args, stored_keys))
        projection = None
        if RELATIVE_KEY in keys:
            projection = eef_projection(env_args, camera, cfg.path)
        if encoder is not None and codes_stored_by(data_attrs, sha):
            encoder = None  # the file holds this encoder's codes of its frames (encode_landmarks.py): read them
        self.seq, dims, self.env_args = load_sequences(cfg.path, keys, cfg.filter_key, encoder, camera, cfg.obs_mode, projection)
        self.spec = ObsSpec(cfg.obs_mode, keys, dims, camera=camera, image_size=image_size, landmark_ckpt=ckpt,
                            landmark_sha256=sha, render_spec=render,
                            projection=None if projection is None else projection.tolist())
        # A demo shorter than T is padded (robomimic's pad_seq_length), but with every demo shorter no
        # window holds T real steps: no goal T steps ahead, no T-step return, and yet training would run.
        longest = int(self.seq.lengths.max())
        if longest < cfg.seq_length:
            raise DatasetError(cfg.path, f"every demo of the split is shorter than the window T={cfg.seq_length} "
                               f"(the longest has {longest} steps)",
                               f"train on longer demos, or lower algo.horizon (and algo.critic.n_step) to at most {longest}",
                               key=f"mask/{cfg.filter_key}" if cfg.filter_key else None)
        self.sampler = WindowSampler(self.seq, cfg.seq_length, cfg.pad_end)

    def _pool_landmarks(self, std: torch.Tensor) -> torch.Tensor:
        """Per-dimension std with the landmark columns replaced by their pooled std, sqrt(mean variance)
        (and, apart, the columns of their offsets from the gripper, RELATIVE_KEY).

        Landmark coordinates share one scale rather than one each: a per-dimension z-score blows the
        sub-pixel jitter of a nearly static landmark up to unit variance, as large to the networks as
        the gripper's travel. One scale keeps every coordinate in the same units, so how far each
        landmark moves, against the others, survives normalisation. (The alternative, a ~1 px floor
        under per-dimension stds, would depend on the frame size and still rescale each landmark on
        its own.) Low-dim keys (eef pose, gripper...) are in different units and keep their own."""
        std = std.clone()
        for key in (LANDMARK_KEY, RELATIVE_KEY):  # each in image units; the offsets spread wider than the positions
            if key in self.spec.keys:
                cols = self.spec.columns(key)
                std[cols] = std[cols].pow(2).mean().sqrt()
        return std

    def obs_stats(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and std of the training split's observations: per dimension, one shared std for the
        landmark coordinates (_pool_landmarks); floored so that constant dims stay finite."""
        return self.seq.obs.mean(0), self._pool_landmarks(self.seq.obs.std(0)).clamp(min=1e-3)

    def displacement_std(self, steps: int) -> torch.Tensor:
        """Std of s_{t+steps} - s_t over every window start (raw units); pooled over the landmark
        coordinates, as obs_stats' std is, so that IRIS's residual goals do not blow up a static
        landmark's jitter either."""
        w = WindowSampler(self.seq, steps, pad_end=False)  # whole T-step displacements only
        d, t = w.start_demo, w.start_t
        end = self.seq.obs_start[d] + torch.minimum(t + steps, self.seq.lengths[d])
        return self._pool_landmarks((self.seq.obs[end] - self.seq.obs[self.seq.obs_start[d] + t]).std(0))

    def train_dataloader(self) -> DataLoader:
        # A resumed run draws fresh batches rather than replaying the first ones: the stream's seed
        # includes the step the run restarts from.
        step = self.trainer.global_step if self.trainer is not None else 0
        return DataLoader(_Batches(self.sampler, self.cfg.batch_size, self.cfg.seed * 1_000_003 + step), batch_size=None)
