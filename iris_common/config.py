"""YAML configs: a file is a mapping of sections; files merge in order, then `a.b.c=value` overrides
(the value parsed as YAML), which must name a key the config has, so that a typo fails loudly."""

from __future__ import annotations

import copy
import os

import yaml

from iris_common.files import atomic_output


def load_yaml(path: str | os.PathLike) -> dict:
    """A YAML mapping (an empty file is an empty one)."""
    with open(path) as f:
        cfg = yaml.safe_load(f) or {}
    if not isinstance(cfg, dict):
        raise ValueError(f"{path}: a config is a YAML mapping of sections, got {type(cfg).__name__}")
    return cfg


def save_yaml(cfg: dict, path: str | os.PathLike) -> None:
    """Write cfg as YAML, keys in their order, via a temporary name, so a reader never sees half a file."""
    with atomic_output(path) as tmp, open(tmp, "w") as f:
        yaml.safe_dump(cfg, f, sort_keys=False)


def merge(base: dict, extra: dict) -> dict:
    """A copy of `base` with `extra` merged in, section by section (a dict into a dict, anything else replaced)."""
    out = copy.deepcopy(base)
    for k, v in extra.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


def apply_overrides(cfg: dict, overrides: list[str], open_sections: tuple[str, ...] = ()) -> dict:
    """Return a copy of cfg with each 'a.b.c=value' set; unknown keys are an error naming the known ones.

    In `open_sections` (top-level sections that hold a subset of a schema's fields, checked against that
    schema where they are read) an override may also add a key the section lacks."""
    cfg = copy.deepcopy(cfg)
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep:
            raise ValueError(f"override '{item}' is not key=value (e.g. train.batch_size=16)")
        *parents, leaf = key.strip().split(".")
        node = cfg
        for i, part in enumerate(parents):
            if not isinstance(node.get(part), dict):
                sections = sorted(k for k, v in node.items() if isinstance(v, dict))
                raise ValueError(f"override '{item}': no section '{'.'.join(parents[:i + 1])}'; sections: {sections}")
            node = node[part]
        if leaf not in node and not (len(parents) == 1 and parents[0] in open_sections):
            raise ValueError(f"override '{item}': unknown key '{key}'; keys here: {sorted(node)}")
        try:
            node[leaf] = yaml.safe_load(raw)
        except yaml.YAMLError as e:
            problem = str(getattr(e, "problem", None) or e).splitlines()[0]
            hint = ("; quote a list item that holds '=' or brackets, e.g. \"train_overrides=['data.obs_keys=[a,b]']\""
                    if "=" in raw else "; fix: write it as YAML (closed brackets, quoted strings)")
            raise ValueError(f"override '{item}': the value is not YAML ({problem}){hint}") from None
    return cfg
