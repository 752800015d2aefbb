"""Training configs: configs/iris/base.yaml, the algorithm's file, task files, then `key.sub=value` overrides."""

from __future__ import annotations

import os

from iris_common.config import apply_overrides, load_yaml, merge
from iris_vision.algos import check_algo
from iris_vision.config_files import find_config, shipped

# rollout: holds overrides of evaluation settings (train.eval_every > 0), whose schema is EvalConfig's
# and which the evaluator checks when it reads them: an override may set any of its fields there.
EVAL_SECTIONS = ("rollout",)


def algo_config(algo: str) -> dict:
    """configs/iris/<algo>.yaml; one that says `derive: <other>` is the other algorithm's config with its own
    sections merged over it, so that an ablation takes IRIS's settings instead of a copy that drifts."""
    algo_file = shipped(f"iris/{check_algo(algo)}.yaml")
    if not algo_file.exists():
        raise ValueError(f"{algo_file}: no config for the registered algorithm {algo!r}; fix: add one (its `algo:` "
                         "section, or `derive: <algo>` and what differs)")
    own = load_yaml(algo_file)
    parent = own.pop("derive", None)
    return merge(algo_config(check_algo(parent, f"{algo_file}: 'derive'")), own) if parent else own


def load_config(algo: str, files: list[str | os.PathLike] = (), overrides: list[str] = ()) -> dict:
    """base.yaml, then configs/iris/<algo>.yaml, then `files` in order, then `overrides`.

    A file may hold an `algos:` mapping (algorithm name -> its `algo` overrides), so that one task
    file, e.g. graph_reach.yaml, tunes every algorithm; a name there that is not registered is an
    error, since its settings would otherwise be dropped without a word."""
    cfg = merge(load_yaml(shipped("iris/base.yaml")), algo_config(algo))
    for f in files:
        extra = load_yaml(find_config(f))
        per_algo = extra.pop("algos", {}) or {}
        for name in per_algo:
            check_algo(name, f"{f}: 'algos'")
        cfg = merge(cfg, extra)
        cfg["algo"] = merge(cfg["algo"], per_algo.get(algo, {}))
    cfg["algo"]["name"] = algo
    return override(cfg, overrides)


def override(cfg: dict, overrides: list[str]) -> dict:
    """A copy of a training config with `key.sub=value` overrides applied (also to a saved DIR/config.yaml, on --resume)."""
    return apply_overrides(cfg, overrides, open_sections=EVAL_SECTIONS)
