#!/usr/bin/env python
"""IRIS's goals along a rollout: what its cVAE proposes and what its value picks, against the object.

    python scripts/trace_goals.py --ckpt policy.ckpt [--seed 1000 1001 ...] [--steps 120] [--set key=value ...]

For each instance (seed, as evaluate.py's), one episode of --steps steps acting as the evaluator
does; at every re-planning step (each T = algo.horizon steps) a table row: the end effector's
distance to the task's object, how far the proposed goals' and the held goal's end-effector moves
point toward it (cosine, +1 straight at it), and the values. `--set` takes evaluate.py's settings
(configs/eval.yaml), e.g. `--set goal_samples=10` to trace IRIS proposing M = 10 goals per re-plan.
Prints markdown; nothing is written.
"""

from __future__ import annotations

import argparse
import sys

from iris_vision.cli import below_minimum, fail


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ckpt", required=True)
    p.add_argument("--seed", type=int, nargs="+", default=[1000], help="test instances (evaluate.py's seeds)")
    p.add_argument("--steps", type=int, default=120)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="an evaluation setting, e.g. --set goal_samples=10 (repeatable)")
    args = p.parse_args(argv)
    if problem := below_minimum(args, steps=1):
        return fail(problem)

    from iris_vision.eval.config import EvaluationError, load_eval_config
    from iris_vision.eval.goal_trace import format_trace, trace_goals
    from iris_vision.eval.observer import load_source

    try:
        cfg = load_eval_config(overrides=args.overrides)  # configs/eval.yaml, then --set
        policy = load_source(args.ckpt)
        for seed in args.seed:
            print(format_trace(trace_goals(policy, seed, args.steps, cfg), seed) + "\n")
    except (OSError, ValueError, EvaluationError) as e:
        return fail(e)
    return 0


if __name__ == "__main__":
    sys.exit(main())
