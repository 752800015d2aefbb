"""An experiment: algorithms x seeds x dataset subsets, each trained (scoring checkpoints as it goes
and keeping the best, as the paper did) and then its best checkpoint evaluated on the full set of
fixed instances. Rerunning the same command skips finished runs and resumes interrupted ones.

    RUN/experiment.yaml                            the experiment config, as run
    RUN/<subset>/<algo>/seed_<s>/                  a training run (scripts/train_iris.py's layout)
    RUN/<subset>/<algo>/seed_<s>/eval/             step_<k>.ckpt and step_<k>.eval/ (training-time scores), best.ckpt
    RUN/<subset>/<algo>/seed_<s>/final/            metrics.json, traces.npz, videos of the best checkpoint
"""

from __future__ import annotations

import json
import os
from dataclasses import replace
from pathlib import Path

import yaml

from iris_vision.eval.evaluate import EvalConfig, checkpoint_evaluator, evaluate, load_eval_config, write_outputs
from iris_vision.eval.metrics import one_line
from iris_vision.eval.report import subset_dir
from landmark.config import save_config

REQUIRED = ("name", "dataset", "algos", "seeds", "subsets")
# obs: low_dim, image or image_proprio (iris_vision.data.sequence.OBS_MODES), for training and evaluation alike
DEFAULTS = {"obs": "low_dim", "landmark_ckpt": None, "train_config": [], "train_overrides": [], "eval_every": 0,
            "train_eval": {}, "final_eval": {}}


def load_experiment(path: str | os.PathLike, overrides: list[str] = ()) -> dict:
    """The YAML, defaults filled in, then `key=value` overrides (e.g. seeds=[0] or final_eval.episodes=20)."""
    from iris_vision.algos.config import apply_override, load_yaml, merge

    cfg = merge(DEFAULTS, load_yaml(path))
    missing = [k for k in REQUIRED if k not in cfg]
    if missing:
        raise KeyError(f"{path}: experiment config lacks {missing}")
    for o in overrides:
        apply_override(cfg, o)
    return cfg


def _eval_config(section: dict, **fields) -> EvalConfig:
    return replace(load_eval_config(), **{**section, **fields})


def run_one(cfg: dict, subset: str | None, algo: str, seed: int, run_dir: Path, progress: bool = True) -> dict:
    """Train one (subset, algo, seed) unless done, then evaluate its best checkpoint; returns the final metrics."""
    from iris_vision.algos.config import load_config
    from iris_vision.training.run import train

    final = run_dir / "final"
    if (final / "metrics.json").exists():
        return json.loads((final / "metrics.json").read_text())
    if not (run_dir / "policy.ckpt").exists():
        overrides = [*cfg["train_overrides"], f"train.seed={seed}", f"train.eval_every={int(cfg['eval_every'])}",
                     "data.filter_key=" + ("null" if subset in (None, "none", "all") else subset)]
        train_cfg = load_config(algo, cfg["train_config"], overrides)
        resume = (run_dir / "checkpoints" / "last.ckpt").exists()
        if not resume and (run_dir / "config.yaml").exists():
            (run_dir / "config.yaml").unlink()  # a start that died before its first checkpoint: start it again
        scorer = checkpoint_evaluator(_eval_config(cfg["train_eval"], progress=False, obs=cfg["obs"])) if cfg["eval_every"] else None
        train(train_cfg, cfg["dataset"], run_dir, obs_mode=cfg["obs"], landmark_ckpt=cfg["landmark_ckpt"], resume=resume,
              evaluate=scorer, progress=progress)
    best = run_dir / "eval" / "best.ckpt"
    ckpt = best if best.exists() else run_dir / "policy.ckpt"
    # obs: a run directory's checkpoint from another observation mode is an error, not a silently mixed table
    ev = evaluate(str(ckpt), _eval_config(cfg["final_eval"], out=str(final), progress=progress, obs=cfg["obs"]))
    write_outputs(ev, final, {"checkpoint": str(ckpt), "algo": algo, "seed": seed, "subset": subset_dir(subset), "horizon": ev.horizon})
    print(f"{subset_dir(subset)}/{algo}/seed_{seed}: {one_line(ev.metrics)}", flush=True)
    return ev.metrics


def run_experiment(cfg: dict, out: str | os.PathLike, progress: bool = True) -> Path:
    """Every (subset, algo, seed) of `cfg` under `out`; refuses a directory that holds another experiment."""
    out = Path(out)
    saved = out / "experiment.yaml"
    if saved.exists():
        before = yaml.safe_load(saved.read_text())
        if before != cfg:
            changed = sorted(k for k in set(before) | set(cfg) if before.get(k) != cfg.get(k))
            raise ValueError(f"{out} holds an experiment with other settings ({changed}); choose another --out, "
                             "or rerun with the same config to resume it")
    else:
        save_config(cfg, saved)
    for subset in cfg["subsets"]:
        for algo in cfg["algos"]:
            for seed in cfg["seeds"]:
                run_one(cfg, subset, algo, int(seed), out / subset_dir(subset) / algo / f"seed_{seed}", progress)
    return out
