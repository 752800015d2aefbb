#!/usr/bin/env python
"""Where the gripper went down to grasp, against where the object rested, for finished evaluations.

    python scripts/grasp_spots.py EVAL_DIR [EVAL_DIR ...]

EVAL_DIR is an evaluation's output (evaluate.py's --out, or a run's final/): its metrics.json names the
checkpoint (whose task resets each episode's instance, by its seed, to find the object's resting centre) and
its traces.npz holds the end effector and the object per step. For each directory, a markdown row: the
shares of episodes whose gripper came within 1, 2 and 4 cm (horizontally) of the resting spot while at grasp
height (4 cm above the object's centre or lower), those that never went that low, the median x (depth) and y
misses of the episodes that went low more than 2 cm off, the mean ± std of every low episode's x and y
offset (a bias against scatter), the share whose object rose 5 cm off its rest, and how many failed
episodes left it tipped over, pushed more than 1.5 cm or in place ("–" for an evaluation made before the
object's path was kept). Nothing renders; nothing is written.
"""

from __future__ import annotations

import argparse
import sys

from iris_vision.cli import fail


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("eval_dirs", nargs="+", metavar="EVAL_DIR")
    args = p.parse_args(argv)

    from iris_vision.eval.config import EvaluationError
    from iris_vision.eval.grasp_spots import format_grasp_spots, grasp_spots

    try:
        runs = {d: grasp_spots(d) for d in args.eval_dirs}
    except (OSError, ValueError, KeyError, EvaluationError) as e:
        return fail(e)
    print(format_grasp_spots(runs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
