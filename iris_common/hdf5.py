"""What both packages know of a robomimic-layout HDF5 file: the one error that names a place in it
(file, demo, key), what is wrong and the fix; reads that name a damaged chunk that way; and the
order of its demos (demo_2 before demo_10)."""

from __future__ import annotations

import os
import re
from collections.abc import Iterable

import h5py
import numpy as np


class DatasetError(ValueError):
    """A problem with an input or output file, on one line: where (file, demo, key), what, and how to fix it."""

    def __init__(self, path: str | os.PathLike, problem: str, fix: str, demo: str | None = None, key: str | None = None):
        where = str(path) + (f": {demo}" if demo else "") + (f": '{key}'" if key else "")
        super().__init__(f"{where}: {problem}; fix: {fix}")

    def __reduce__(self):
        # Raised in a worker process, it travels to the parent as a pickle; rebuilt from its message,
        # since the default (calling __init__ with the message alone) would fail there.
        return _dataset_error_from_message, (str(self),)


def _dataset_error_from_message(message: str) -> DatasetError:
    error = DatasetError.__new__(DatasetError)
    ValueError.__init__(error, message)
    return error


def demo_sort_key(name: str) -> tuple[int, str]:
    """demo_<i> by i; other names after every demo_<i>, by name."""
    m = re.fullmatch(r"demo_(\d+)", name)
    return (int(m.group(1)) if m else 1 << 62, name)


def read(ds: h5py.Dataset, index=()) -> np.ndarray:
    """`ds[index]`; where a chunk does not decode (a damaged file, whose h5py OSError names neither the
    demo, the key nor the fix), a DatasetError naming them. Every reader of a dataset's arrays uses it."""
    try:
        return ds[index]
    except OSError as e:
        raise damaged(ds, e) from None


def damaged(ds: h5py.Dataset, e: BaseException) -> DatasetError:
    """The one-line error for an array of `ds`'s file that cannot be read: file, demo, key and the fix."""
    parts = ds.name.strip("/").split("/")
    demo, key = (parts[1], "/".join(parts[2:])) if parts[0] == "data" and len(parts) > 2 else (None, "/".join(parts))
    remake = "re-render it (scripts/render_images.py)" if key.endswith("_image") else "re-create it"
    return DatasetError(ds.file.filename, f"cannot be read ({str(e).splitlines()[0]})",
                        f"the file is damaged: {remake}, or copy it again", demo=demo, key=key)


def check_readable(f: h5py.File, names: Iterable[str]) -> None:
    """Decode every chunked array of the demos `names` once (contiguous ones have no chunk to damage),
    so that a damaged chunk is refused up front, named, instead of being copied into an output as it is."""
    arrays: list[h5py.Dataset] = []
    for name in names:
        f["data"][name].visititems(lambda _, obj: arrays.append(obj) if isinstance(obj, h5py.Dataset) else None)
    for ds in arrays:
        if ds.chunks is not None:
            # 256 rows at a time: a read per chunk costs 20x more in h5py's selection code than the decoding
            for start in range(0, len(ds), 256) if ds.ndim else [None]:
                read(ds, () if start is None else np.s_[start:start + 256])
