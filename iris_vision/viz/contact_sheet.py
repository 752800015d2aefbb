"""A PNG contact sheet of dataset frames: one row per demo, frames evenly spaced in time."""

from __future__ import annotations

import os

import h5py
import numpy as np

from iris_vision.data.robomimic_hdf5 import demo_names, read


def contact_sheet(path: str | os.PathLike, image_key: str, max_demos: int = 4, per_demo: int = 6) -> np.ndarray:
    rows = []
    with h5py.File(path, "r") as f:
        for name in demo_names(f)[:max_demos]:
            frames = f["data"][name]["obs"][image_key]
            idx = np.linspace(0, len(frames) - 1, per_demo).round().astype(int)
            rows.append(np.concatenate([read(frames, i) for i in idx], axis=1))
    return np.concatenate(rows, axis=0)


def write_png(image: np.ndarray, out: str | os.PathLike) -> None:
    import imageio.v3 as iio

    iio.imwrite(out, image, extension=".png")  # a PNG whatever the name ends with (a temporary OUT.partial)
