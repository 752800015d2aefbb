"""An experiment: algorithms x seeds x dataset subsets, each trained (scoring periodic checkpoints as
it goes when eval_every > 0) and then one checkpoint, chosen by the experiment's one `select` rule,
evaluated on the full set of fixed instances. Rerunning the same command skips finished runs and
resumes interrupted ones.

The protocol, checked by load_experiment so that every row of a table is measured alike:
  - select: final (the default) tests each run's last checkpoint; select: best tests the best of the
    periodic checkpoints by the training-time evaluation (train_eval), as the paper did, and so
    needs eval_every > 0.
  - Training-time evaluation uses its own instances, seeds TRAIN_EVAL_SEED + i (configs/eval.yaml's
    selection:) unless train_eval.seed says otherwise, which must not overlap the test's (final_eval,
    seeds 1000 + i by configs/eval.yaml): a checkpoint chosen on test instances would score its own
    selection, not the policy.
  - train_eval and final_eval hold overrides of evaluation settings (EvalConfig's fields, over
    configs/eval.yaml's selection: and over the file itself respectively); an unknown key is refused.
  - Selection and test use one horizon: the horizons the two evaluations resolve to (train_eval over
    configs/eval.yaml's selection:, final_eval; unset, the task's horizon there) must agree.
  - algo_eval: {algo: overrides} holds an algorithm's own acting settings, over train_eval and final_eval
    alike (IRIS's goal_samples, which other algorithms refuse); the instances and the horizon stay the
    experiment's (PROTOCOL_FIELDS are refused there), one for every row of its table. A section for a
    registered algorithm outside `algos` stays unused, so that `--set algos=[bc_rnn]` runs one model of
    a table's config as the whole config would.

    RUN/experiment.yaml                            the experiment config, as run
    RUN/<subset>/<algo>/seed_<s>/                  a training run (scripts/train_iris.py's layout)
    RUN/<subset>/<algo>/seed_<s>/eval/             step_<k>.ckpt and step_<k>.eval/ (training-time scores), best.ckpt
    RUN/<subset>/<algo>/seed_<s>/final/            metrics.json (with select, checkpoint, checkpoint_step,
                                                   horizon), traces.npz, videos of the selected checkpoint
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

import yaml

from iris_common.config import apply_overrides, load_yaml, merge, save_yaml
from iris_vision.config_files import find_config
from iris_vision.data.robomimic_hdf5 import open_dataset, read_env_args
from iris_vision.eval.config import (
    EVAL_FILE,
    EvalConfig,
    EvaluationError,
    check_settings,
    eval_config,
    run_horizon,
    selection_config,
)
from iris_vision.eval.evaluate import Evaluation, checkpoint_evaluator, evaluate, write_outputs
from iris_vision.eval.metrics import one_line
from iris_vision.experiment.report import subset_dir
from landmark.checkpoints import load_checkpoint

REQUIRED = ("name", "dataset", "algos", "seeds", "subsets")
# obs: one of iris_vision.data.observations.OBS_MODES, for training and evaluation alike
# The selection seeds' default, from its one home, configs/eval.yaml's selection: (which a training
# config's rollout: starts from too).
TRAIN_EVAL_SEED = selection_config().seed
SELECT_RULES = ("final", "best")
ERRORS_DIR = "final_errors"  # RUN/<subset>/<algo>/seed_<s>/final_errors/: a final evaluation that had errors
EVAL_SECTIONS = ("train_eval", "final_eval")  # overrides of evaluation settings, checked against EvalConfig
PROTOCOL_FIELDS = ("episodes", "seed", "horizon")  # evaluation settings algo_eval may not change per algorithm
# train_eval holds the seed, although selection_config supplies it, so that RUN/experiment.yaml records
# which instances selected the checkpoints (the report states them).
DEFAULTS = {"obs": "low_dim", "landmark_ckpt": None, "train_config": [], "train_overrides": [], "eval_every": 0,
            "select": "final", "train_eval": {"seed": TRAIN_EVAL_SEED}, "final_eval": {}, "algo_eval": {}}


def load_experiment(path: str | os.PathLike, overrides: list[str] = ()) -> dict:
    """The YAML, defaults filled in, then `key=value` overrides (e.g. seeds=[0] or final_eval.seed=2000)."""
    own = load_yaml(find_config(path))
    for section in EVAL_SECTIONS:  # the file's own keys, by its name
        check_settings(own.get(section), f"{path}: {section}")
    cfg = merge(DEFAULTS, own)
    missing = [k for k in REQUIRED if k not in cfg]
    if missing:
        raise KeyError(f"{path}: experiment config lacks {missing}")
    cfg = apply_overrides(cfg, overrides, open_sections=EVAL_SECTIONS)
    for section in EVAL_SECTIONS:  # what --set added or replaced (`final_eval={episodes: 5}`)
        cfg[section] = dict(check_settings(cfg[section], f"--set {section}"))
    # a whole-section override (`train_eval={episodes: 5}`) keeps the record of the selection seed
    cfg["train_eval"].setdefault("seed", TRAIN_EVAL_SEED)
    check_protocol(cfg, path)
    check_runs(cfg, path)
    check_algo_eval(cfg, path)
    return cfg


def check_runs(cfg: dict, path: str | os.PathLike = "experiment") -> None:
    """Refuse an algorithm or observation mode nobody knows now, not when its turn comes in the
    matrix, hours of earlier runs later."""
    from iris_vision.algos import check_algo
    from iris_vision.data.observations import OBS_MODES

    algos = cfg["algos"]
    if not isinstance(algos, list):  # `algos: iris` would run one algorithm per letter
        raise ValueError(f"{path}: 'algos': {algos!r} is not a list; fix: write algos: [{algos}]")
    for algo in algos:
        check_algo(algo, f"{path}: 'algos'")
    if cfg["obs"] not in OBS_MODES:
        raise ValueError(f"{path}: 'obs': unknown observation mode {cfg['obs']!r}; fix: choose one of {', '.join(OBS_MODES)}")


def check_algo_eval(cfg: dict, path: str | os.PathLike = "experiment") -> None:
    """Refuse algo_eval settings for an unknown algorithm, or ones that would test one algorithm on other
    instances or another horizon than the rest; an empty section reads as {}."""
    from iris_vision.algos import check_algo

    sections = cfg["algo_eval"]
    if not isinstance(sections, dict):
        raise ValueError(f"{path}: 'algo_eval': {sections!r} is not a mapping of algorithm to evaluation settings; "
                         "fix: write e.g. algo_eval: {iris: {goal_samples: 10}}")
    for algo, section in sections.items():
        check_algo(algo, f"{path}: algo_eval")
        sections[algo] = check_settings(section, f"{path}: algo_eval.{algo}")
        fixed = [k for k in PROTOCOL_FIELDS if k in sections[algo]]
        if fixed:
            raise ValueError(f"{path}: algo_eval.{algo}: {fixed[0]!r} is the protocol's, the same for every algorithm "
                             "of a table; fix: set it in train_eval / final_eval")


def check_protocol(cfg: dict, path: str | os.PathLike = "experiment") -> None:
    """Refuse an experiment whose selection could leak into its test, or whose rule is not one of ours."""
    select, every = cfg["select"], int(cfg["eval_every"] or 0)
    if select not in SELECT_RULES:
        raise ValueError(f"{path}: select: {select!r} is not a selection rule; choose one of {', '.join(SELECT_RULES)}")
    if select == "best" and every <= 0:
        raise ValueError(f"{path}: select: best picks among the training-time evaluations, but eval_every is {every}; "
                         "set eval_every > 0 (e.g. train.ckpt_every), or select: final")
    if every <= 0:
        return  # train_eval never runs: nothing to leak, no horizon to match
    selection, test = train_eval_config(cfg), final_eval_config(cfg)
    (a, n), (b, m) = (selection.seed, selection.episodes), (test.seed, test.episodes)
    if a < b + m and b < a + n:
        raise ValueError(f"{path}: training-time evaluation seeds {a}..{a + n - 1} (train_eval) overlap the test seeds "
                         f"{b}..{b + m - 1} (final_eval), so checkpoints would be scored on test instances; "
                         f"set train_eval.seed to {b + m} or more (default {TRAIN_EVAL_SEED}), or move final_eval.seed")
    check_horizons(cfg, selection, test, path)


def check_horizons(cfg: dict, selection: EvalConfig, test: EvalConfig, path: str | os.PathLike = "experiment") -> None:
    """Refuse a checkpoint selected under another horizon than it is tested with, by the settings the two
    evaluations run with: a horizon from configs/eval.yaml's selection: or the task's (unset) counts too."""
    if not (selection.horizon or test.horizon):
        return  # both the task's
    env_args = None
    if not (selection.horizon and test.horizon):  # one is the task's, which only the dataset names
        with open_dataset(cfg["dataset"]) as f:
            env_args = read_env_args(f)
    h1, h2 = (run_horizon(s, env_args) for s in (selection, test))
    if h1 != h2:
        o1, o2 = (_horizon_origin(cfg[k], s) for k, s in zip(EVAL_SECTIONS, (selection, test)))
        raise ValueError(f"{path}: train_eval.horizon {h1}{o1} differs from final_eval.horizon {h2}{o2}; a checkpoint "
                         "must be selected under the horizon it is tested with: set train_eval.horizon and "
                         "final_eval.horizon alike")


def _horizon_origin(section: dict, settings: EvalConfig) -> str:
    """Where a horizon its own section does not set came from, for check_horizons' message."""
    if not settings.horizon:
        return f" (unset: the task's, {EVAL_FILE}: horizons)"
    return "" if section.get("horizon") else f" ({EVAL_FILE}: selection)"


def selected_checkpoint(cfg: dict, run_dir: Path) -> Path:
    """The checkpoint the experiment's `select` rule tests. select: best without a best.ckpt (no
    training-time evaluation ran, e.g. eval_every > train.max_steps) is an error, not a quiet
    fallback to the final checkpoint, which would mix two rules in one table."""
    if cfg["select"] == "final":
        return run_dir / "policy.ckpt"
    best = run_dir / "eval" / "best.ckpt"
    if not best.exists():
        raise FileNotFoundError(f"{best}: select: best, but this run has no training-time evaluation (eval_every "
                                f"{cfg['eval_every']} > train.max_steps?); lower eval_every, or select: final")
    return best


def checkpoint_step(path: Path) -> int | None:
    """The gradient step a Lightning checkpoint was saved at (best.ckpt is a copy of eval/step_<k>.ckpt)."""
    step = load_checkpoint(path, "policy checkpoint").get("global_step")
    return None if step is None else int(step)


def train_eval_config(cfg: dict, algo: str | None = None, **fixed) -> EvalConfig:
    """The training-time evaluation's settings: configs/eval.yaml's selection, then train_eval, then algo's algo_eval."""
    return selection_config(("train_eval", cfg["train_eval"]), *_algo_layer(cfg, algo), **fixed)


def final_eval_config(cfg: dict, algo: str | None = None, **fixed) -> EvalConfig:
    """The test's settings: configs/eval.yaml, then final_eval, then algo's algo_eval."""
    return eval_config(("final_eval", cfg["final_eval"]), *_algo_layer(cfg, algo), **fixed)


def _algo_layer(cfg: dict, algo: str | None) -> list[tuple[str, dict | None]]:
    return [(f"algo_eval.{algo}", cfg["algo_eval"].get(algo))] if algo else []


def run_one(cfg: dict, subset: str | None, algo: str, seed: int, run_dir: Path, progress: bool = True) -> dict:
    """Train one (subset, algo, seed) unless done, then evaluate its selected checkpoint; returns the final metrics."""
    from iris_vision.algos.config import load_config
    from iris_vision.training.run import train

    final = run_dir / "final"
    if (final / "metrics.json").exists():
        return json.loads((final / "metrics.json").read_text())
    if not (run_dir / "policy.ckpt").exists():
        overrides = [*cfg["train_overrides"], f"train.seed={seed}", f"train.eval_every={int(cfg['eval_every'])}",
                     "data.filter_key=" + ("null" if subset in (None, "none", "all") else subset)]
        train_cfg = load_config(algo, cfg["train_config"], overrides)
        resume = (run_dir / "checkpoints" / "last.ckpt").exists()  # train() restarts a start that saved no checkpoint
        scorer = (checkpoint_evaluator(train_eval_config(cfg, algo, progress=False, obs=cfg["obs"]))
                  if cfg["eval_every"] else None)
        train(train_cfg, cfg["dataset"], run_dir, obs_mode=cfg["obs"], landmark_ckpt=cfg["landmark_ckpt"], resume=resume,
              evaluate=scorer, progress=progress)
    ckpt = selected_checkpoint(cfg, run_dir)
    # obs: a run directory's checkpoint from another observation mode is an error, not a silently mixed table
    ev = evaluate(str(ckpt), final_eval_config(cfg, algo, out=str(final), progress=progress, obs=cfg["obs"]))
    _refuse_errors(ev, run_dir, ckpt)
    write_outputs(ev, final, {"checkpoint": str(ckpt), "select": cfg["select"], "checkpoint_step": checkpoint_step(ckpt),
                              "algo": algo, "seed": seed, "subset": subset_dir(subset), "horizon": ev.horizon})
    print(f"{subset_dir(subset)}/{algo}/seed_{seed}: {one_line(ev.metrics)}", flush=True)
    return ev.metrics


class RunErrors(EvaluationError):
    """Final evaluations with episodes that ended in an error: those runs are not finished."""


def _refuse_errors(ev: Evaluation, run_dir: Path, ckpt: Path) -> None:
    """An episode that raised or lost its worker measured nothing, so an evaluation with errors is
    not the run's result: its records go to ERRORS_DIR (to read), final/metrics.json is not written,
    and a rerun evaluates the run again instead of skipping it as finished."""
    errors = [e for e in ev.episodes if e.error is not None]
    if not errors:
        shutil.rmtree(run_dir / ERRORS_DIR, ignore_errors=True)  # an earlier failed try's records
        return
    path = write_outputs(ev, run_dir / ERRORS_DIR, {"checkpoint": str(ckpt)})
    raise RunErrors(f"{run_dir}: {len(errors)} of {len(ev.episodes)} final-evaluation episodes ended in an error "
                    f"(episode {errors[0].index}: {errors[0].error}); records in {path}; not recorded as finished, "
                    "so a rerun evaluates it again")


def run_experiment(cfg: dict, out: str | os.PathLike, progress: bool = True) -> Path:
    """Every (subset, algo, seed) of `cfg` under `out`; refuses a directory that holds another experiment.
    A run whose final evaluation had errors does not stop the others; RunErrors names them at the end."""
    out = Path(out)
    saved = out / "experiment.yaml"
    if saved.exists():
        before = merge(DEFAULTS, yaml.safe_load(saved.read_text()))  # a key added to DEFAULTS since it was saved
        if before != cfg:
            changed = sorted(k for k in set(before) | set(cfg) if before.get(k) != cfg.get(k))
            raise ValueError(f"{out}: holds an experiment with other settings ({changed}); fix: choose another --out, "
                             "or rerun with the same config to resume it")
    else:
        save_yaml(cfg, saved)
    failed = []
    for subset in cfg["subsets"]:
        for algo in cfg["algos"]:
            for seed in cfg["seeds"]:
                try:
                    run_one(cfg, subset, algo, int(seed), out / subset_dir(subset) / algo / f"seed_{seed}", progress)
                except RunErrors as e:
                    print(f"error: {e}", file=sys.stderr, flush=True)
                    failed.append(f"{subset_dir(subset)}/{algo}/seed_{seed}")
    if failed:
        raise RunErrors(f"{len(failed)} run(s) not finished, their final evaluations had errors: {', '.join(failed)}; "
                        f"fix the cause and rerun (python scripts/make_report.py {out} reports the finished ones)")
    return out
