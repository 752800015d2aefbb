"""Add landmark codes to a dataset: obs/landmarks (N, 2K) float32, and next_obs/landmarks where next_obs exists."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import h5py
import numpy as np
import torch

from iris_common.files import atomic_output, check_new_output, output_lock
from iris_vision.data.checks import check_frames_upright
from iris_vision.data.observations import LANDMARK_KEY
from iris_vision.data.robomimic_hdf5 import DatasetError, check_readable, demo_names, open_dataset, read
from landmark.progress import progress_bar


def encode_dataset(encoder: torch.nn.Module, src: str | os.PathLike, out: str | os.PathLike, progress: bool = True) -> int:
    """Copy SRC to OUT with landmark codes added; SRC is never opened for writing. Returns frames encoded.

    The encoder must have `camera`, `image_size`, `checkpoint` and `sha256` (a LandmarkEncoder);
    its checkpoint path and hash are recorded in data.attrs['landmark_ckpt'] / ['landmark_ckpt_sha256'].
    """
    src, out = Path(src), check_new_output(out, inputs=[src])
    with output_lock(out):
        return _encode_dataset(encoder, src, out, progress)


def _encode_dataset(encoder: torch.nn.Module, src: Path, out: Path, progress: bool) -> int:
    image = f"{encoder.camera}_image"
    with open_dataset(src) as f:
        names = demo_names(f)
        for name in names:
            g = f["data"][name]
            if "obs" not in g or image not in g["obs"]:
                raise DatasetError(src, f"has no frames of camera '{encoder.camera}', which the landmark checkpoint was "
                                   "trained on", f"render them: python scripts/render_images.py --dataset {src} --out F.hdf5 "
                                   f"--camera {encoder.camera} --size {encoder.image_size}",
                                   demo=name, key=f"obs/{image}")
            shape = g["obs"][image].shape[1:]
            if shape != (encoder.image_size, encoder.image_size, 3):
                size = encoder.image_size
                raise DatasetError(src, f"frames are {shape}, the landmark checkpoint expects ({size}, {size}, 3)",
                                   f"render at --size {size}, or train landmarks at this size", demo=name, key=f"obs/{image}")
            # The encoder reads float frames as [0, 1]: floats in 0-255 would encode to garbage codes.
            if g["obs"][image].dtype != np.uint8:
                raise DatasetError(src, f"frames are {g['obs'][image].dtype}, not uint8 (0-255)",
                                   "store frames as uint8, as scripts/render_images.py writes them",
                                   demo=name, key=f"obs/{image}")
        steps = sum(len(f["data"][name]["obs"][image]) for name in names)
        # The output is a copy of every array of SRC: a damaged chunk is named here, in SRC, not copied on.
        check_readable(f, names)
    check_frames_upright(src, encoder.camera)
    frames = 0
    # The copy, and float32 codes for obs and next_obs, plus HDF5's own metadata.
    room = src.stat().st_size + 2 * steps * 4 * int(getattr(encoder, "code_dim", 64)) + (1 << 20)
    with atomic_output(out, size=room) as tmp:
        shutil.copyfile(src, tmp)
        with h5py.File(tmp, "r+") as f:
            for name in progress_bar(names, desc="encoding", unit="demo", disable=not progress):
                g = f["data"][name]
                images = read(g["obs"][image])
                codes = _encode(encoder, images)
                _replace(g["obs"], codes)
                frames += len(codes)
                if "next_obs" in g and image in g["next_obs"]:
                    next_images = read(g["next_obs"][image])
                    # next_obs[t] is obs[t+1] in robomimic's layout: reuse those codes and encode only the
                    # last frame, which halves the work and keeps next_obs/landmarks[t] == obs/landmarks[t+1].
                    if len(next_images) == len(images) and np.array_equal(next_images[:-1], images[1:]):
                        next_codes = np.concatenate([codes[1:], _encode(encoder, next_images[-1:])])
                    else:
                        next_codes = _encode(encoder, next_images)
                    _replace(g["next_obs"], next_codes)
            f["data"].attrs["landmark_ckpt"] = str(encoder.checkpoint)
            f["data"].attrs["landmark_ckpt_sha256"] = str(encoder.sha256)
            f["data"].attrs["landmark_camera"] = encoder.camera
    return frames


def _encode(encoder: torch.nn.Module, images: np.ndarray) -> np.ndarray:
    return encoder(images).cpu().numpy().astype(np.float32)


def _replace(group: h5py.Group, codes: np.ndarray) -> None:
    """Write `codes` as group/landmarks, replacing codes an earlier encoder left there."""
    if LANDMARK_KEY in group:
        del group[LANDMARK_KEY]
    group.create_dataset(LANDMARK_KEY, data=codes)
