#!/usr/bin/env python
"""Collect demonstrations into a robomimic-layout HDF5 file.

    python scripts/collect_demos.py --task {lift,can,graph_reach} [--num-demos N] --out OUT.hdf5
        [--robot Panda] [--seed S] [--workers W] [--policy scripted|random]

--policy scripted (default): goal-reaching, suboptimal, multimodal demonstrators; only demos that
reach the goal are kept, each ending at its first success. Defaults mirror the IRIS paper: Lift 137
demos, Can 225, Graph Reach 250. --policy random: smoothed random actions (robosuite tasks), for
tests and pipeline checks. Same seed, same file; rerun an
interrupted command to resume. A worker that dies is replaced and its attempt run again;
SIGTERM/SIGINT end the workers and exit 143/130, finished attempts kept for the rerun.
"""

from __future__ import annotations

import argparse
import os
import sys

from iris_vision.cli import below_minimum, fail
from iris_vision.interrupts import exits_on_signals

DEFAULT_DEMOS = {"lift": 137, "can": 225, "graph_reach": 250}


@exits_on_signals("finished attempts stay in OUT.parts; rerun the same command to resume")
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="lift", choices=sorted(DEFAULT_DEMOS))
    p.add_argument("--robot", default="Panda", choices=["Panda", "Sawyer"])
    p.add_argument("--num-demos", type=int, default=None, help="default: the paper's dataset size for the task")
    p.add_argument("--policy", default="scripted", choices=["scripted", "random"])
    p.add_argument("--steps", type=int, default=40, help="steps per random-policy demo")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)

    bad = below_minimum(args, num_demos=1, steps=1)
    if bad:
        return fail(bad)

    from iris_vision.demos.collect import CollectSpec, collect

    spec = CollectSpec(task=args.task, policy=args.policy, robot=args.robot, seed=args.seed, random_steps=args.steps)
    num = DEFAULT_DEMOS[args.task] if args.num_demos is None else args.num_demos
    try:
        report = collect(spec, num, args.out, workers=args.workers, progress=not args.quiet)
    except (ValueError, RuntimeError) as e:
        return fail(e)
    print(f"wrote {report.kept} demos ({report.transitions} transitions) to {args.out}; "
          f"demonstrator success rate {report.kept}/{report.attempted} = {100 * report.success_rate:.0f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
