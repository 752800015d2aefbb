"""YAML configs with command-line overrides: `--set section.key=value` (value parsed as YAML)."""

from __future__ import annotations

import copy
import os

import yaml


def load_config(path: str | os.PathLike) -> dict:
    with open(path) as f:
        cfg = yaml.safe_load(f) or {}
    if not isinstance(cfg, dict):
        raise ValueError(f"{path}: a config is a YAML mapping of sections, got {type(cfg).__name__}")
    return cfg


def apply_overrides(cfg: dict, overrides: list[str]) -> dict:
    """Return a copy of cfg with each 'a.b.c=value' set; unknown keys are an error naming the known ones."""
    cfg = copy.deepcopy(cfg)
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep:
            raise ValueError(f"override '{item}' is not key=value (e.g. train.batch_size=16)")
        *parents, leaf = key.strip().split(".")
        node = cfg
        for i, part in enumerate(parents):
            if not isinstance(node.get(part), dict):
                raise ValueError(f"override '{item}': no section '{'.'.join(parents[:i + 1])}'; sections: {sorted(k for k, v in node.items() if isinstance(v, dict))}")
            node = node[part]
        if leaf not in node:
            raise ValueError(f"override '{item}': unknown key '{key}'; keys here: {sorted(node)}")
        node[leaf] = yaml.safe_load(raw)
    return cfg


def save_config(cfg: dict, path: str | os.PathLike) -> None:
    """Write cfg as YAML via a temporary name, so a reader never sees half a file."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    path = os.fspath(path)
    with open(path + ".tmp", "w") as f:
        yaml.safe_dump(cfg, f, sort_keys=False)
    os.replace(path + ".tmp", path)
