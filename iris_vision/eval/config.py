"""Evaluation settings: EvalConfig is their one schema, configs/eval.yaml the one file of their defaults.

The file holds the protocol (the test's instances, the policy's precision, each task's horizon) and,
under `selection:`, what a training-time evaluation that scores checkpoints changes of it (its own
instances, seeds 5000 + i). Every other place holds overrides of EvalConfig's fields, read through
eval_config / selection_config, which refuse an unknown key naming where it stands:
  scripts/evaluate.py --config FILE and --set key=value
  an experiment's train_eval: (over selection:) and final_eval:    iris_vision/experiment/runner.py
  a training config's rollout: (over selection:), train.eval_every > 0    configs/iris/base.yaml
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, fields, replace

from iris_common.config import apply_overrides, load_yaml
from iris_vision.config_files import find_config, shipped

EVAL_FILE = shipped("eval.yaml")
SECTIONS = ("horizons", "selection")  # parts of configs/eval.yaml that are not settings of one evaluation


class EvaluationError(RuntimeError):
    """The evaluation cannot run at all (bad checkpoint, missing encoder, env that cannot be built)."""


_FILE = load_yaml(EVAL_FILE)
_PROTOCOL = {k: v for k, v in _FILE.items() if k not in SECTIONS}


# The defaults are configs/eval.yaml's (whose comments say what each means); the fields without one
# there are how a run is made, not what it measures.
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
    goal_samples: int | None = _PROTOCOL["goal_samples"]  # IRIS's M at acting time; None: the checkpoint's algo.goal.num_samples
    precision: str = _PROTOCOL["precision"]  # "bf16": the landmark encoder and the policy run under bf16 autocast
    obs: str | None = None  # the observation mode the policy must have been trained with; None: whatever its checkpoint says
    backend: str = "auto"  # OpenGL backend: auto, egl, osmesa
    hang_timeout_s: float | None = _PROTOCOL["hang_timeout_s"]  # a worker silent this long is killed; its group ends in errors
    progress: bool = True


FIELDS = tuple(f.name for f in fields(EvalConfig))


def check_settings(section: dict | None, where: str) -> dict:
    """`section` (None, an empty YAML section, is {}) when it is a mapping of EvalConfig fields, else a
    one-line ValueError naming `where` (the file and section) and the key."""
    if section is None:
        return {}
    if not isinstance(section, dict):
        raise ValueError(f"{where}: {section!r} is not a mapping of evaluation settings; fix: write e.g. {{episodes: 10}}")
    for key in section:
        if key not in FIELDS:
            raise ValueError(f"{where}: unknown evaluation setting {key!r}; fix: use one of {', '.join(FIELDS)}")
    return section


check_settings(_PROTOCOL, str(EVAL_FILE))  # the defaults themselves: a typo there would be ignored otherwise
SELECTION = check_settings(_FILE.get("selection"), f"{EVAL_FILE}: selection")


def eval_config(*layers: tuple[str, dict | None], **fixed) -> EvalConfig:
    """EvalConfig's defaults, then each (where, overrides) layer in order, each checked against the schema,
    then `fixed`, what the caller decides itself (e.g. out, progress; None = keep)."""
    cfg = EvalConfig()
    for where, section in layers:
        cfg = replace(cfg, **check_settings(section, where))
    return replace(cfg, **{k: v for k, v in fixed.items() if v is not None})


def selection_config(*layers: tuple[str, dict | None], **fixed) -> EvalConfig:
    """As eval_config, configs/eval.yaml's `selection:` first: a training-time evaluation that scores
    checkpoints, on instances of its own rather than the test's."""
    return eval_config((f"{EVAL_FILE}: selection", SELECTION), *layers, **fixed)


def task_horizon(env_args: dict) -> int:
    """The fixed horizon for a task, from configs/eval.yaml (`horizons:` by env_name)."""
    horizons = _FILE["horizons"]
    name = env_args["env_name"]
    if name not in horizons:
        raise EvaluationError(f"{EVAL_FILE}: no horizon for task {name!r} (known: {sorted(horizons)}); "
                              "add one there or pass --horizon")
    return int(horizons[name])


def run_horizon(cfg: EvalConfig, env_args: dict | None) -> int:
    """The horizon an evaluation runs with: its own, else the task's (env_args is read only then)."""
    return int(cfg.horizon or task_horizon(env_args))


def load_eval_config(path: str | os.PathLike = EVAL_FILE, overrides: list[str] = (), **fixed) -> EvalConfig:
    """scripts/evaluate.py's settings: configs/eval.yaml (or the file of overrides `path`), then `key=value`
    overrides of any field, then `fixed` (None = keep)."""
    data = {k: v for k, v in load_yaml(find_config(path)).items() if k not in SECTIONS}
    # set on the file's resolved settings, so that --set may name any field, not only those the file lists
    settings = apply_overrides(asdict(eval_config((str(path), data))), overrides)
    return eval_config(("--set", settings), **fixed)
