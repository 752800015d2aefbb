#!/usr/bin/env python
"""Evaluate policies closed-loop in their task, as the IRIS paper's Table I scored them.

    python scripts/evaluate.py --ckpt policy.ckpt [--ckpt other.ckpt ...] [--episodes 100] [--horizon H]
        [--workers W] [--seed S] [--video K] [--out DIR] [--dataset F.hdf5] [--config configs/eval.yaml]
        [--set key=value ...] [--obs low_dim|image|image_proprio|image_relative]

Episode i uses seed S + i (default 1000), so every model meets the same task instances. Image
policies (trained with --obs image, image_proprio or image_relative) render every frame live and
encode it with their landmark encoder; image_proprio and image_relative ones also read the robot's
eef pose and gripper from the simulator. Each checkpoint records its observation mode; with --obs, one trained in another mode
is an error. `--set goal_samples=M` has an IRIS policy propose M goals per re-plan (its value picks
one) instead of its training config's algo.goal.num_samples.
Writes DIR/metrics.json (success_rate, mean_success_length, task_return, episodes,
errors, wall_s, env_steps_per_s, per_episode), DIR/eval_config.yaml, DIR/traces.npz (positions
per step), and with --video K: DIR/videos/episode_<i>.mp4 and DIR/contact_sheet.png.
DIR defaults to <ckpt stem>_eval beside the checkpoint; with several checkpoints, --out DIR
holds one DIR/<run dir>_<ckpt stem> each. With several checkpoints or --dataset, ends with a
markdown table (and a row for the demonstrations). Exit status 3 when some episodes ended in an
error (their records say why); 143 or 130 when stopped by SIGTERM or SIGINT (the workers end, and
the checkpoints already evaluated keep their outputs).
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import asdict
from pathlib import Path

from iris_vision.cli import below_minimum, fail
from iris_vision.data.observations import OBS_MODES
from iris_vision.interrupts import exits_on_signals


@exits_on_signals("the evaluations that finished are written; the interrupted one wrote no metrics.json")
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ckpt", action="append", required=True,
                   help="a policy checkpoint (policy.ckpt, eval/best.ckpt, ...); repeatable")
    p.add_argument("--episodes", type=int)
    p.add_argument("--horizon", type=int, help="default: the task's horizon in configs/eval.yaml")
    p.add_argument("--workers", type=int, help="worker processes (0: in this process)")
    p.add_argument("--seed", type=int)
    p.add_argument("--video", type=int, help="record the first K episodes")
    p.add_argument("--out", help="output directory (default: beside each checkpoint, <ckpt stem>_eval)")
    p.add_argument("--dataset", help="robomimic-layout file whose demonstrations (all of them) to add to the table")
    p.add_argument("--config", default=None, help="a YAML of overrides of configs/eval.yaml's settings (the defaults)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a setting, e.g. --set num_envs=5 (repeatable)")
    p.add_argument("--backend", choices=["auto", "egl", "osmesa"])
    p.add_argument("--obs", choices=OBS_MODES,
                   help="the observation mode the checkpoints must have been trained with (default: each one's own)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    bad = below_minimum(args, episodes=1, horizon=1, workers=0, video=0)
    if bad:
        return fail(bad)

    import yaml

    from iris_common.files import atomic_output, check_new_output, output_lock
    from iris_vision.data.robomimic_hdf5 import DatasetError
    from iris_vision.eval.config import EVAL_FILE, EvaluationError, load_eval_config
    from iris_vision.eval.evaluate import evaluate, write_outputs
    from iris_vision.eval.metrics import length_text, one_line
    from iris_vision.experiment.report import dataset_row

    ckpts = [Path(c) for c in args.ckpt]
    rows, errors = [], 0
    for ckpt, out in zip(ckpts, _out_dirs(ckpts, args.out)):
        try:
            cfg = load_eval_config(args.config or EVAL_FILE, args.overrides, episodes=args.episodes, horizon=args.horizon,
                                   workers=args.workers, seed=args.seed, video=args.video, backend=args.backend, obs=args.obs,
                                   out=str(out), progress=False if args.quiet else None)
            check_new_output(out, inputs=[ckpt], directory=True)  # --out a file, the checkpoint say: refused before the rollouts
            with output_lock(out):  # a second evaluation into the same --out stops at once, naming this one's pid
                with atomic_output(out / "eval_config.yaml") as tmp:
                    tmp.write_text(yaml.safe_dump({"checkpoint": str(ckpt), **asdict(cfg)}, sort_keys=False))
                ev = evaluate(str(ckpt), cfg)
                # In the try: a disk that refuses metrics.json or the videos is one line too.
                path = write_outputs(ev, out, {"checkpoint": str(ckpt), "seed": cfg.seed, "horizon": ev.horizon})
        except (EvaluationError, DatasetError, FileNotFoundError, KeyError, ValueError) as e:
            return fail(e)
        print(f"{ckpt}: {one_line(ev.metrics)} -> {path}", flush=True)
        m = ev.metrics
        rows.append(f"| {ckpt} | {m['success_rate']:.1f} | {length_text(m)} | {m['task_return']:.1f} | {m['errors']} |")
        errors += m["errors"]
    if len(ckpts) > 1 or args.dataset:
        print(f"\n{cfg.episodes} episodes each, seeds {cfg.seed}..{cfg.seed + cfg.episodes - 1}\n")
        print("| model | success % | length (successful) | task return | errors |\n|---|---|---|---|---|")
        print("\n".join(rows))
        if args.dataset:
            print(dataset_row(args.dataset, None))
    return 3 if errors else 0


def _out_dirs(ckpts: list[Path], out: str | None) -> list[Path]:
    """One output directory per checkpoint: beside it, --out itself, or --out/<run dir>_<stem>[_k]."""
    if out is None:
        return [c.with_name(c.stem + "_eval") for c in ckpts]
    if len(ckpts) == 1:
        return [Path(out)]
    names: list[str] = []
    for c in ckpts:
        name = f"{c.resolve().parent.name}_{c.stem}"
        names.append(name if name not in names else f"{name}_{len(names)}")
    return [Path(out) / n for n in names]


if __name__ == "__main__":
    sys.exit(main())
