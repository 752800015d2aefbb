"""What both packages know of a robomimic-layout HDF5 file: the one error that names a place in it
(file, demo, key), what is wrong and the fix; and the order of its demos (demo_2 before demo_10)."""

from __future__ import annotations

import os
import re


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
