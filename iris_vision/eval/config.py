"""Evaluation settings: configs/eval.yaml (the protocol's defaults and each task's horizon), then overrides."""

from __future__ import annotations

import os
from dataclasses import dataclass

from iris_common.config import apply_overrides, load_yaml
from iris_vision.config_files import find_config, shipped

HORIZONS_FILE = shipped("eval.yaml")


class EvaluationError(RuntimeError):
    """The evaluation cannot run at all (bad checkpoint, missing encoder, env that cannot be built)."""


# The protocol's defaults have one home, configs/eval.yaml (whose comments say what each means);
# the fields below without one there are how a run is made, not what it measures.
_PROTOCOL = load_yaml(HORIZONS_FILE)


@dataclass
class EvalConfig:
    episodes: int = _PROTOCOL["episodes"]
    seed: int = _PROTOCOL["seed"]  # episode i uses seed + i
    horizon: int | None = None  # None: the task's horizon from configs/eval.yaml
    workers: int = _PROTOCOL["workers"]  # processes; 0 runs in this process (no crash isolation)
    num_envs: int = _PROTOCOL["num_envs"]  # episodes stepped in lockstep per group
    video: int = _PROTOCOL["video"]  # record the first `video` episodes (MP4 + contact sheet row)
    out: str | None = None  # where videos go (the caller writes metrics.json)
    fast_render: bool | None = _PROTOCOL["fast_render"]  # None: as the training frames were rendered (their render_spec)
    max_error_mm: float | None = _PROTOCOL["max_error_mm"]
    precision: str = _PROTOCOL["precision"]  # "bf16": the landmark encoder and the policy run under bf16 autocast
    obs: str | None = None  # the observation mode the policy must have been trained with; None: whatever its checkpoint says
    backend: str = "auto"  # OpenGL backend: auto, egl, osmesa
    hang_timeout_s: float | None = _PROTOCOL["hang_timeout_s"]  # a worker silent this long is killed; its group ends in errors
    progress: bool = True



def task_horizon(env_args: dict) -> int:
    """The fixed horizon for a task, from configs/eval.yaml (`horizons:` by env_name)."""
    horizons = load_yaml(HORIZONS_FILE)["horizons"]
    name = env_args["env_name"]
    if name not in horizons:
        raise EvaluationError(f"{HORIZONS_FILE}: no horizon for task {name!r} (known: {sorted(horizons)}); "
                              "add one there or pass --horizon")
    return int(horizons[name])



def load_eval_config(path: str | os.PathLike = HORIZONS_FILE, overrides: list[str] = (), **fields) -> EvalConfig:
    """configs/eval.yaml (or `path`), then `key=value` overrides, then explicit fields (None = keep)."""
    data = load_yaml(find_config(path))
    data.pop("horizons", None)
    data = apply_overrides(data, overrides)
    known = set(EvalConfig.__dataclass_fields__)
    unknown = sorted(set(data) - known)
    if unknown:
        raise KeyError(f"{path}: unknown evaluation settings {unknown} (known: {sorted(known)})")
    data.update({k: v for k, v in fields.items() if v is not None})
    return EvalConfig(**data)


def seed_range(section: dict) -> tuple[int, int]:
    """(first seed, episodes) of an evaluation section, configs/eval.yaml filling what it leaves out."""
    base = load_eval_config()
    return int(section.get("seed", base.seed)), int(section.get("episodes", base.episodes))
