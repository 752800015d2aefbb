#!/usr/bin/env python
"""Run an experiment matrix end to end: algorithms x seeds x dataset subsets, each trained (with
training-time evaluations when eval_every > 0), then the checkpoint its `select` rule names (final,
or best by the training-time evaluation, whose seeds must not overlap the test's) evaluated on the
full set of fixed instances; then write the report.

    python scripts/run_experiment.py --config configs/experiments/graph_reach.yaml [--out RUN_DIR]
        [--set key=value ...]        e.g. --set seeds=[0] --set final_eval.episodes=20
                                     --set "algo_eval={iris: {goal_samples: 10}}" (one algorithm's own)

RUN_DIR defaults to runs/experiments/<name>. Rerun the same command to resume: finished runs are
skipped, interrupted trainings resume from their last checkpoint. RUN_DIR/report.md at the end
(also: python scripts/make_report.py RUN_DIR at any time). A run whose final evaluation had
episodes ending in an error is not finished: its records go to <run>/final_errors/, a rerun
evaluates it again, and the exit status is 3 (130/143 when interrupted by SIGINT/SIGTERM).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from iris_vision.cli import fail
from iris_vision.interrupts import exits_on_signals


@exits_on_signals("finished runs stay; rerun the same command to resume (a training from its last checkpoint)")
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", required=True)
    p.add_argument("--out")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    args = p.parse_args(argv)

    from iris_common.files import check_new_output, output_lock
    from iris_vision.data.robomimic_hdf5 import DatasetError
    from iris_vision.eval.config import EvaluationError
    from iris_vision.experiment.report import make_report
    from iris_vision.experiment.runner import RunErrors, load_experiment, run_experiment

    try:
        cfg = load_experiment(args.config, args.overrides)
        out = check_new_output(args.out or Path("runs/experiments") / cfg["name"], inputs=[cfg["dataset"]], directory=True)
        with output_lock(out):  # a second run of the same experiment stops at once, naming this one's pid
            out = run_experiment(cfg, out, progress=not args.quiet)
            report = make_report(out)
    except RunErrors as e:  # as evaluate.py: 3 when episodes ended in an error (those runs stay unfinished)
        return fail(e, 3)
    except (DatasetError, EvaluationError, FileNotFoundError, FileExistsError, KeyError, ValueError) as e:
        return fail(e)
    print(report.read_text())
    print(f"wrote {report}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
