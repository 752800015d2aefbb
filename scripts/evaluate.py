#!/usr/bin/env python
"""Evaluate a policy closed-loop in its task, as the IRIS paper's Table I scored it.

    python scripts/evaluate.py --ckpt policy.ckpt [--episodes 100] [--horizon H] [--workers W]
        [--seed S] [--video K] [--out DIR] [--config configs/eval.yaml] [--set key=value ...]

Episode i uses seed S + i (default 1000), so every model meets the same task instances. Image
policies (trained with --obs image) render every frame live and encode it with their landmark
encoder. Writes DIR/metrics.json (success_rate, mean_success_length, task_return, episodes,
errors, wall_s, env_steps_per_s, per_episode), DIR/eval_config.yaml, DIR/traces.npz (positions
per step), and with --video K: DIR/videos/episode_<i>.mp4 and DIR/contact_sheet.png.
Exit status 3 when some episodes ended in an error (their records say why).
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import asdict
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ckpt", required=True, help="a policy checkpoint (policy.ckpt, eval/best.ckpt, ...)")
    p.add_argument("--episodes", type=int)
    p.add_argument("--horizon", type=int, help="default: the task's horizon in configs/eval.yaml")
    p.add_argument("--workers", type=int, help="worker processes (0: in this process)")
    p.add_argument("--seed", type=int)
    p.add_argument("--video", type=int, help="record the first K episodes")
    p.add_argument("--out", help="output directory (default: beside the checkpoint, <ckpt stem>_eval)")
    p.add_argument("--config", default=None, help="evaluation YAML (default configs/eval.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a setting, e.g. --set num_envs=5 (repeatable)")
    p.add_argument("--backend", choices=["auto", "egl", "osmesa"])
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    import yaml

    from iris_vision.data.files import atomic_output
    from iris_vision.data.robomimic_hdf5 import DatasetError
    from iris_vision.eval.evaluate import HORIZONS_FILE, EvaluationError, evaluate, load_eval_config, write_outputs
    from iris_vision.eval.metrics import one_line

    ckpt = Path(args.ckpt)
    out = Path(args.out) if args.out else ckpt.with_name(ckpt.stem + "_eval")
    try:
        cfg = load_eval_config(args.config or HORIZONS_FILE, args.overrides, episodes=args.episodes, horizon=args.horizon,
                               workers=args.workers, seed=args.seed, video=args.video, backend=args.backend,
                               out=str(out), progress=False if args.quiet else None)
        with atomic_output(out / "eval_config.yaml") as tmp:
            tmp.write_text(yaml.safe_dump({"checkpoint": str(ckpt), **asdict(cfg)}, sort_keys=False))
        ev = evaluate(str(ckpt), cfg)
    except (EvaluationError, DatasetError, FileNotFoundError, KeyError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    path = write_outputs(ev, out, {"checkpoint": str(ckpt), "seed": cfg.seed, "horizon": ev.horizon})
    print(f"{ckpt}: {one_line(ev.metrics)} -> {path}")
    return 3 if ev.metrics["errors"] else 0


if __name__ == "__main__":
    sys.exit(main())
