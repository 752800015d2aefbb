#!/usr/bin/env python
"""Write an experiment's report: RUN_DIR/report.md with Table I (mean ± std over seeds; its caption
states the selection rule, the test seeds and the horizon), the dataset-size study, learning
curves (RUN_DIR/learning_curves.png) and, for Graph Reach, rollout paths over the demonstrations
(RUN_DIR/graph_reach_paths.png).

    python scripts/make_report.py RUN_DIR        (a directory made by scripts/run_experiment.py)
"""

from __future__ import annotations

import argparse
import sys

from iris_vision.cli import fail


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir")
    args = p.parse_args(argv)
    from iris_vision.experiment.report import make_report

    try:
        out = make_report(args.run_dir)
    except (FileNotFoundError, KeyError, ValueError) as e:
        return fail(e)
    print(out.read_text())
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
