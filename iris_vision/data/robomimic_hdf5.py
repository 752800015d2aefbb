"""robomimic's HDF5 dataset layout: reading, validating and writing.

    data                  attrs: total (transitions), env_args (JSON)
    data/demo_<i>         attrs: num_samples, model_file (MJCF XML)
        states (N, D)     flattened MuJoCo [time, qpos, qvel]
        actions (N, A)    rewards (N,)    dones (N,)
        obs/<key> (N, ...)    next_obs/<key> (N, ...) optional
    mask/<filter_key>     array of demo names (bytes)
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from iris_common.files import atomic_output
from iris_common.hdf5 import DatasetError, check_readable, damaged, demo_sort_key, read  # noqa: F401  (the readers of iris_vision import them from here)

log = logging.getLogger(__name__)


@dataclass
class Demo:
    """One demonstration, in memory."""

    actions: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    states: np.ndarray | None = None
    obs: dict[str, np.ndarray] = field(default_factory=dict)
    next_obs: dict[str, np.ndarray] | None = None
    model_file: str | None = None
    attrs: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.actions)


def demo_names(f: h5py.File) -> list[str]:
    """Demo group names in numeric order (demo_2 before demo_10)."""
    return sorted((k for k in f["data"].keys() if isinstance(f["data"][k], h5py.Group)), key=demo_sort_key)


def read_env_args(f: h5py.File) -> dict:
    return json.loads(f["data"].attrs["env_args"])


def read_masks(f: h5py.File) -> dict[str, list[str]]:
    if "mask" not in f:
        return {}
    return {k: [n.decode() if isinstance(n, bytes) else str(n) for n in f["mask"][k][()]] for k in f["mask"]}


def missing_demos(f: h5py.File, members: Iterable[str]) -> list[str]:
    """The demos of a mask's `members` that data/ lacks, in mask order."""
    return [m for m in members if m not in f["data"]]


def listing(names: list[str], most: int = 3) -> str:
    """'a, b, c' or 'a, b, c and 4 more': a list of demo names short enough for a one-line message."""
    more = len(names) - most
    return ", ".join(names[:most]) + (f" and {more} more" if more > 0 else "")


_warned: set[str] = set()


def warn_once(message: str) -> None:
    """Log a dataset warning once per process: a run opens its dataset several times."""
    if message not in _warned:
        _warned.add(message)
        log.warning("warning: %s", message)


def read_demo(f: h5py.File, name: str, load_images: bool = True) -> Demo:
    g = f["data"][name]

    def group(key: str) -> dict[str, np.ndarray] | None:
        if key not in g:
            return None
        return {k: read(g[key][k]) for k in g[key] if load_images or g[key][k].dtype != np.uint8}

    return Demo(
        actions=read(g["actions"]),
        rewards=read(g["rewards"]) if "rewards" in g else np.zeros(len(g["actions"])),
        dones=read(g["dones"]) if "dones" in g else np.zeros(len(g["actions"]), dtype=np.int64),
        states=read(g["states"]) if "states" in g else None,
        obs=group("obs") or {},
        next_obs=group("next_obs"),
        model_file=g.attrs.get("model_file"),
        attrs={k: v for k, v in g.attrs.items() if k not in ("num_samples", "model_file")},
    )


# ------------------------------------------------------------------------------------------------
# Validation
# ------------------------------------------------------------------------------------------------
def open_dataset(
    path: str | os.PathLike,
    require_states: bool = False,
    image_keys: Iterable[str] = (),
    image_size: int | None = None,
) -> h5py.File:
    """Open a robomimic-layout file read-only after checking it; raises DatasetError on any problem."""
    path = Path(path)
    if not path.exists():
        raise DatasetError(path, "no such file", "check the path")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise DatasetError(
            path, f"not a readable HDF5 file ({e.__class__.__name__}: {str(e).splitlines()[0]})",
            "the file is truncated or not HDF5; re-create or re-download it",
        ) from None
    try:
        validate(f, path, require_states=require_states, image_keys=tuple(image_keys), image_size=image_size)
    except BaseException:
        f.close()
        raise
    return f


def validate(
    f: h5py.File,
    path: str | os.PathLike,
    require_states: bool = False,
    image_keys: tuple[str, ...] = (),
    image_size: int | None = None,
) -> None:
    if "data" not in f or not isinstance(f["data"], h5py.Group):
        raise DatasetError(path, "has no 'data' group", "a robomimic dataset keeps its demos under data/demo_<i>")
    data = f["data"]
    if "env_args" not in data.attrs:
        raise DatasetError(path, "data has no 'env_args' attribute", "add data.attrs['env_args'] (a JSON string)",
                           key="data.attrs/env_args")
    try:
        env_args = json.loads(data.attrs["env_args"])
        env_args["env_name"]
    except (json.JSONDecodeError, TypeError, KeyError):
        raise DatasetError(path, "data.attrs['env_args'] is not JSON with an 'env_name'",
                           'store {"env_name": ..., "type": 1, "env_kwargs": {...}}', key="data.attrs/env_args") from None
    names = demo_names(f)
    if not names:
        raise DatasetError(path, "has no demos under data/", "add groups data/demo_0, data/demo_1, ...")
    # Only MuJoCo scenes need a model to replay states in (Graph Reach's state is the agent's position).
    require_model = require_states and env_args.get("type", 1) == 1
    total = 0
    action_shape = None
    for name in names:
        total += _validate_demo(data[name], path, name, require_states, require_model, image_keys, image_size)
        # One action width for the whole file: a policy has one output, an environment one action space.
        shape = data[name]["actions"].shape[1:]
        if action_shape is not None and shape != action_shape:
            raise DatasetError(path, f"actions are {shape}-shaped per step, earlier demos' {action_shape}",
                               "every demo of a file must act in the same action space", demo=name, key="actions")
        action_shape = shape
    if "total" in data.attrs and int(data.attrs["total"]) != total:
        raise DatasetError(path, f"data.attrs['total'] is {int(data.attrs['total'])} but the demos hold {total} transitions",
                           "set data.attrs['total'] to the sum of num_samples", key="data.attrs/total")
    # A mask naming absent demos is left by robomimic's `dataset_states_to_obs.py --n K`, which copies
    # every mask of the full file: the rest of the file is sound, so warn here and refuse only where
    # that mask is used (sequence.split_names, for the training split).
    for key, members in read_masks(f).items():
        missing = missing_demos(f, members)
        if missing:
            warn_once(f"{path}: 'mask/{key}' names demos the file lacks ({listing(missing)}); training on "
                      "that mask is refused, the rest of the file is usable")


def _validate_demo(g, path, name, require_states, require_model, image_keys, image_size) -> int:
    if not isinstance(g, h5py.Group):
        raise DatasetError(path, "is not a group", "demos are groups holding actions, states, obs/...", demo=name)
    if "actions" not in g:
        raise DatasetError(path, "has no 'actions'", "every demo needs an (N, A) actions dataset", demo=name, key="actions")
    n = len(g["actions"])
    if n == 0:  # no step to learn from or render; and every reader indexes a demo's last step
        raise DatasetError(path, "has 0 steps", "drop this demo (and its entries in mask/*), or re-collect it",
                           demo=name, key="actions")
    lengths = {"actions": n}
    for key in ("states", "rewards", "dones"):
        if key in g:
            lengths[key] = len(g[key])
    for sub in ("obs", "next_obs"):
        if sub in g:
            for k in g[sub]:
                lengths[f"{sub}/{k}"] = len(g[sub][k])
    bad = {k: v for k, v in lengths.items() if v != n}
    if bad:
        key, length = next(iter(bad.items()))
        raise DatasetError(path, f"has {length} rows but 'actions' has {n}",
                           "every per-step array of a demo must have one row per action", demo=name, key=key)
    if "num_samples" in g.attrs and int(g.attrs["num_samples"]) != n:
        raise DatasetError(path, f"attrs['num_samples'] is {int(g.attrs['num_samples'])} but the demo has {n} steps",
                           "set num_samples to len(actions)", demo=name, key="attrs/num_samples")
    if require_states:
        if "states" not in g:
            raise DatasetError(path, "has no 'states', which rendering replays",
                               "render only files that store flattened MuJoCo states", demo=name, key="states")
        if require_model and "model_file" not in g.attrs:
            raise DatasetError(path, "has no attrs['model_file'] (the MJCF XML the states belong to)",
                               "store env.sim.model.get_xml() per demo when collecting", demo=name, key="attrs/model_file")
    # Every float array a stage may use: NaN or inf in any of them trains to NaN weights without an error.
    for key in ["actions", "rewards", "dones", "states"] + [f"{s}/{k}" for s in ("obs", "next_obs") if s in g for k in g[s]]:
        if key not in g:
            continue
        ds = g[key]
        if ds.dtype.kind == "f" and ds.ndim < 4:  # 4-D floats are images, refused below and by the frame readers
            values = read(ds)
            if not np.isfinite(values).all():
                bad_row = int(np.argwhere(~np.isfinite(values.reshape(len(values), -1)))[0, 0])
                raise DatasetError(path, f"contains NaN or inf (first at step {bad_row})",
                                   "drop or re-collect this demo", demo=name, key=key)
    for key in image_keys:
        for sub in ("obs", "next_obs"):
            if sub == "next_obs" and "next_obs" not in g:
                continue
            full = f"{sub}/{key}"
            if full not in g:
                raise DatasetError(path, "is missing",
                                   f"render frames first: scripts/render_images.py --camera {key.removesuffix('_image')}",
                                   demo=name, key=full)
            ds = g[full]
            if ds.dtype != np.uint8 or ds.ndim != 4 or ds.shape[-1] != 3:
                raise DatasetError(path, f"is {ds.dtype} {ds.shape}; images must be uint8 (N, H, W, 3)",
                                   "re-render with scripts/render_images.py", demo=name, key=full)
            if image_size is not None and ds.shape[1:3] != (image_size, image_size):
                raise DatasetError(path, f"images are {ds.shape[1]}x{ds.shape[2]}, expected {image_size}x{image_size}",
                                   f"re-render with --size {image_size}", demo=name, key=full)
    return n


# ------------------------------------------------------------------------------------------------
# Writing
# ------------------------------------------------------------------------------------------------
def write_demo(data: h5py.Group, name: str, demo: Demo) -> None:
    g = data.create_group(name)
    g.attrs["num_samples"] = len(demo)
    if demo.model_file is not None:
        g.attrs["model_file"] = demo.model_file
    for k, v in demo.attrs.items():
        g.attrs[k] = v
    if demo.states is not None:
        g.create_dataset("states", data=demo.states)
    g.create_dataset("actions", data=demo.actions)
    g.create_dataset("rewards", data=demo.rewards)
    g.create_dataset("dones", data=demo.dones)
    for sub, arrays in (("obs", demo.obs), ("next_obs", demo.next_obs)):
        if arrays is None:
            continue
        for k, v in arrays.items():
            write_array(g, f"{sub}/{k}", v)


def write_array(g: h5py.Group, key: str, value: np.ndarray) -> None:
    """Images (uint8, 4-D) are chunked per frame and gzip'd: static backgrounds compress well and
    random frame access stays cheap."""
    if value.dtype == np.uint8 and value.ndim == 4:
        g.create_dataset(key, data=value, chunks=(1, *value.shape[1:]), compression="gzip", compression_opts=4)
    else:
        g.create_dataset(key, data=value)


def write_masks(f: h5py.File, masks: dict[str, list[str]]) -> None:
    grp = f.require_group("mask")
    for key, members in masks.items():
        if key in grp:
            del grp[key]
        grp.create_dataset(key, data=np.array([m.encode() for m in members], dtype="S"))


def write_dataset(
    path: str | os.PathLike,
    demos: Iterable[Demo],
    env_args: dict,
    masks: dict[str, list[str]] | None = None,
) -> None:
    """Write a whole robomimic-layout file, atomically (a `.partial` file renamed when complete)."""
    with atomic_output(path) as tmp, h5py.File(tmp, "w") as f:
        data = f.create_group("data")
        total = 0
        for i, demo in enumerate(demos):
            write_demo(data, f"demo_{i}", demo)
            total += len(demo)
        data.attrs["total"] = total
        data.attrs["env_args"] = json.dumps(env_args, sort_keys=True)
        if masks:
            write_masks(f, masks)
