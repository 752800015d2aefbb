"""Where the shipped configs are: configs/ of a checkout, or the copy an installed package carries.

A non-editable `pip install .` has no source tree beside the code, so pyproject.toml ships
configs/ as the package data iris_vision/configs/. A config path a user passes
(`--config configs/iris/graph_reach.yaml`) is read where it stands, relative to the working
directory, as before; one that is not there is looked up among the shipped configs, so the same
command works from any folder.
"""

from __future__ import annotations

import os
from pathlib import Path

CHECKOUT = Path(__file__).resolve().parents[1] / "configs"
INSTALLED = Path(__file__).resolve().parent / "configs"


def config_dir() -> Path:
    """configs/ of the checkout this code runs from, else the installed copy."""
    return CHECKOUT if CHECKOUT.is_dir() else INSTALLED


def shipped(relative: str | os.PathLike) -> Path:
    """A shipped config by its path inside configs/, e.g. shipped("iris/base.yaml")."""
    return config_dir() / relative


def find_config(path: str | os.PathLike) -> Path:
    """`path` if it exists (relative to the working directory), else the shipped config of that name
    (with or without its leading configs/); `path` as given when neither exists, so errors name it."""
    path = Path(path)
    if path.exists() or path.is_absolute():
        return path
    inside = Path(*path.parts[1:]) if path.parts and path.parts[0] == "configs" else path
    return shipped(inside) if shipped(inside).exists() else path
