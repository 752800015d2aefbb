"""Frames of a robomimic-layout HDF5 file, decoded once into memory.

Only what landmark training needs: `data/demo_<i>/obs/<camera>_image` (N, H, W, 3) uint8 and the
`mask/<key>` demo lists. (This package knows nothing of robots; iris_vision has the full reader.)
"""

from __future__ import annotations

import json
import os
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from iris_common.hdf5 import DatasetError, demo_sort_key
from landmark.progress import progress_bar


def image_key(camera: str) -> str:
    return f"{camera}_image"


def only_camera(path: str | os.PathLike) -> str:
    """The camera whose frames the file holds (`obs/<camera>_image` of its first demo); an error unless exactly one."""
    path = Path(path)
    with _open(path) as f:
        names = sorted(f.get("data", {}).keys(), key=demo_sort_key)
        if not names:
            raise DatasetError(path, "has no demos under data/", "a robomimic dataset keeps its demos under data/demo_<i>")
        obs = f["data"][names[0]].get("obs", {})
        cameras = sorted(k[: -len("_image")] for k in obs if k.endswith("_image"))
    if len(cameras) != 1:
        raise DatasetError(path, f"has frames of {len(cameras)} cameras ({cameras})",
                           "render one camera with scripts/render_images.py, or name it with --set data.camera=NAME",
                           demo=names[0], key="obs")
    return cameras[0]


def frames_made(path: str | os.PathLike) -> dict | None:
    """How the file's frames were rendered, as it records it (`data.attrs["render_spec"]`, JSON, written by
    iris_vision's render_images.py), or None for a file that does not say. Opaque here: a landmark checkpoint
    keeps it so that frames rendered for the encoder later can be made the same way."""
    with _open(Path(path)) as f:
        made = f["data"].attrs.get("render_spec") if "data" in f else None
    if made is None:
        return None
    try:
        made = json.loads(made)
    except (TypeError, json.JSONDecodeError):
        raise DatasetError(path, "data.attrs['render_spec'] is not JSON", "re-render the frames with scripts/render_images.py",
                           key="render_spec") from None
    return made if isinstance(made, dict) else None


def _open(path: Path) -> h5py.File:
    if not path.exists():
        raise DatasetError(path, "no such file", "check the path")
    try:
        return h5py.File(path, "r")
    except OSError as e:
        raise DatasetError(path, f"not a readable HDF5 file ({e})", "re-create the file") from None


ROBOMIMIC_SPLIT = ("train", "valid")  # the filter keys robomimic's split_train_val writes (and collection here)


def split_keys(path: str | os.PathLike, masks: Collection[str], train_key: str | None = None,
               valid_key: str | None = None) -> tuple[str, str] | None:
    """The filter keys a split reads (None: every tenth demo held out), by split_demos' rule, from the
    file's filter keys `masks`; a key named but absent is a DatasetError."""
    if train_key is None and valid_key is None:
        return ROBOMIMIC_SPLIT if set(ROBOMIMIC_SPLIT) <= set(masks) else None
    keys = (train_key or ROBOMIMIC_SPLIT[0], valid_key or ROBOMIMIC_SPLIT[1])
    for key in keys:
        if key not in masks:  # a typo would otherwise train on another split than the one asked for
            raise DatasetError(path, f"has no mask/{key} (its filter keys: {sorted(masks)})",
                               "name filter keys the file has, or leave both null (robomimic's train/valid if the file "
                               "has them, else every tenth demo held out)", key="mask")
    return keys


def split_demos(path: str | os.PathLike, train_key: str | None = None,
                valid_key: str | None = None) -> tuple[list[str], list[str]]:
    """Demo names of the training and held-out splits.

    Both filter keys null (the default): robomimic's mask/train and mask/valid when the file has both,
    else every tenth demo (by number, from the first) held out, so that the split is reproducible and a
    small collection without a valid split still trains. A key that is named, "train" and "valid"
    included, must be in the file; the other one, left null, is then its robomimic name.
    """
    path = Path(path)
    with _open(path) as f:
        if "data" not in f:
            raise DatasetError(path, "has no 'data' group", "a robomimic dataset keeps its demos under data/demo_<i>")
        names = sorted(f["data"].keys(), key=demo_sort_key)
        masks = {k: sorted((n.decode() if isinstance(n, bytes) else str(n) for n in f["mask"][k][()]), key=demo_sort_key)
                 for k in f.get("mask", {})}
    keys = split_keys(path, masks, train_key, valid_key)
    if keys is not None:
        return masks[keys[0]], masks[keys[1]]
    if len(names) < 2:
        raise DatasetError(path, f"has {len(names)} demo and no mask/train + mask/valid",
                           "held-out frames need demos of their own: add demos or filter keys")
    held_out = names[::10][: max(1, len(names) // 10)]
    return [n for n in names if n not in held_out], held_out


@dataclass
class Frames:
    """All frames of some demos: images (N, H, W, 3) uint8; demo (N,) index into names; start (D,) offsets."""

    images: np.ndarray
    demo: np.ndarray
    start: np.ndarray
    names: list[str]

    @property
    def lengths(self) -> np.ndarray:
        return np.diff(np.append(self.start, len(self.images)))


def load_frames(path: str | os.PathLike, demos: list[str], camera: str, image_size: int | None = None,
                progress: bool = True) -> Frames:
    """Decode `obs/<camera>_image` of `demos` into one array; checks presence, dtype and size."""
    path = Path(path)
    key = image_key(camera)
    if not demos:
        raise DatasetError(path, "a split names no demos",
                           "give each of the training and held-out filter keys at least one demo")
    chunks, index = [], []
    with _open(path) as f:
        for i, name in enumerate(progress_bar(demos, desc=f"loading {key}", unit="demo", disable=not progress)):
            if name not in f.get("data", {}):
                raise DatasetError(path, "is named by a filter key but does not exist", "rebuild the masks", demo=name)
            g = f["data"][name]
            if "obs" not in g or key not in g["obs"]:
                raise DatasetError(path, f"has no frames for camera '{camera}'",
                                   f"render them: python scripts/render_images.py --dataset {path} --out OUT.hdf5 "
                                   f"--camera {camera}",
                                   demo=name, key=f"obs/{key}")
            d = g["obs"][key]
            if d.dtype != np.uint8 or d.ndim != 4 or d.shape[3] != 3:
                # float frames would be read as [0, 1] and 0-255 ones as [0, 255]: refuse both rather than guess
                raise DatasetError(path, f"is {d.dtype} {d.shape}, not uint8 (N, H, W, 3)",
                                   "store upright uint8 RGB frames (0-255), as scripts/render_images.py writes",
                                   demo=name, key=f"obs/{key}")
            if len(d) == 0:
                raise DatasetError(path, "has 0 frames", "drop this demo (and its entries in mask/*), or re-render it",
                                   demo=name, key=f"obs/{key}")
            if image_size is not None and d.shape[1:3] != (image_size, image_size):
                raise DatasetError(path, f"frames are {d.shape[1]}x{d.shape[2]}, the model expects {image_size}x{image_size}",
                                   f"render at --size {image_size}, or use a model trained at {d.shape[1]}",
                                   demo=name, key=f"obs/{key}")
            try:
                chunks.append(d[()])
            except OSError as e:  # a damaged compressed chunk: h5py's error names neither the demo nor the fix
                raise DatasetError(path, f"cannot be read ({str(e).splitlines()[0]})",
                                   "the file is damaged: re-render it (scripts/render_images.py), or copy it again",
                                   demo=name, key=f"obs/{key}") from None
            index.append(np.full(len(d), i, dtype=np.int64))
    lengths = np.array([len(c) for c in chunks])
    return Frames(np.concatenate(chunks), np.concatenate(index), np.concatenate([[0], np.cumsum(lengths)[:-1]]), list(demos))
