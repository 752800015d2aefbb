"""YAML configs: files merged in order, then `key.sub=value` overrides (values parsed as YAML)."""

from __future__ import annotations

import copy
import os
from pathlib import Path

import yaml

from landmark.config import load_config as load_yaml  # the one YAML-mapping reader of the project

CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs" / "iris"


def merge(base: dict, extra: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in extra.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


def apply_override(cfg: dict, assignment: str) -> None:
    """`train.batch_size=50` sets cfg['train']['batch_size'] = 50; the key must exist (typos fail loudly)."""
    if "=" not in assignment:
        raise ValueError(f"override {assignment!r} is not key.path=value")
    path, text = assignment.split("=", 1)
    keys = path.strip().split(".")
    node = cfg
    for i, k in enumerate(keys[:-1]):
        if not isinstance(node.get(k), dict):
            raise KeyError(f"override {assignment!r}: no section {'.'.join(keys[:i + 1])!r} in the config")
        node = node[k]
    if keys[-1] not in node:
        raise KeyError(f"override {assignment!r}: no key {path!r} in the config (known here: {sorted(node)})")
    node[keys[-1]] = yaml.safe_load(text)


def load_config(algo: str, files: list[str | os.PathLike] = (), overrides: list[str] = ()) -> dict:
    """base.yaml, then configs/iris/<algo>.yaml, then `files` in order, then `overrides`.

    A file may hold an `algos:` mapping (algorithm name -> its `algo` overrides), so that one task
    file, e.g. graph_reach.yaml, tunes every algorithm."""
    algo_file = CONFIG_DIR / f"{algo}.yaml"
    if not algo_file.exists():
        known = sorted(p.stem for p in CONFIG_DIR.glob("*.yaml") if p.stem != "base")
        raise ValueError(f"no config {algo_file} for algorithm {algo!r} (configs exist for: {known})")
    cfg = merge(load_yaml(CONFIG_DIR / "base.yaml"), load_yaml(algo_file))
    for f in files:
        extra = load_yaml(f)
        per_algo = extra.pop("algos", {}) or {}
        cfg = merge(cfg, extra)
        cfg["algo"] = merge(cfg["algo"], per_algo.get(algo, {}))
    cfg["algo"]["name"] = algo
    for o in overrides:
        apply_override(cfg, o)
    return cfg
